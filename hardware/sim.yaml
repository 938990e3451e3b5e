# The default rig: every device simulated over one shared World (a garment lying on a table).
# Geometry and limits mirror the paper's rig (UR5, WSG 50 with a GelSight finger, Kinect 2 about 1 m
# above the table, tilted 23.5 degrees). World frame: table plane x-y, z up, table surface at z = 0, metres.
name: sim
workspace:            # every TCP target must lie in this box (metres, world frame)
  x_m: [-0.40, 0.40]
  y_m: [-0.35, 0.35]
  z_m: [0.0, 0.40]
limits:
  max_speed_m_s: 0.25         # linear TCP speed, any move
  max_accel_m_s2: 1.0
  max_grip_force_n: 40.0      # WSG 50 can do 80 N; the GelSight elastomer should not see more than this
  max_gripper_speed_mm_s: 420.0
  max_width_mm: 110.0         # WSG 50 stroke
procedure:
  safe_height_m: 0.15
  approach_speed_m_s: 0.10
  descent_speed_m_s: 0.005    # the paper's 5 mm/s
  descent_below_top_m: 0.012
  min_tcp_height_m: 0.004
  open_width_mm: 60.0
  close_speed_mm_s: 4.0       # slow, even closure: about 10-25 GelSight frames on a fold
  grip_force_threshold_n: 20.0
  max_frames: 60
  max_consecutive_faults: 3
devices:
  arm: {driver: sim}
  gripper: {driver: sim}
  tactile:
    driver: sim
    model: gelsight           # gelsight (the lab sensor of the paper's era) | gelsight_mini: its real calibration
    fps: 30.0
    width: 640
    height: 480
  depth:
    driver: sim
    width: 512                # Kinect 2 depth resolution
    rgb: false                # true: also a shaded colour image registered to the depth (DepthFrame.rgb)
    height: 424
    K:                        # intrinsics, pixels (Kinect 2 depth: about 70 x 60 degrees field of view)
      - [365.0, 0.0, 256.0]
      - [0.0, 365.0, 212.0]
      - [0.0, 0.0, 1.0]
    T_cam_to_world:           # camera (OpenCV axes: x right, y down, z forward) to world, metres
      - [1.000000, 0.000000, 0.000000, 0.000000]
      - [0.000000, -0.917060, 0.398749, -0.434812]
      - [0.000000, -0.398749, -0.917060, 1.000000]
      - [0.000000, 0.000000, 0.000000, 1.000000]
sim:
  n_sensors: 5                # distinct simulated GelSight elastomers; one is chosen per session
  gripper_approach_speed_mm_s: 200.0  # fingers close quickly until they meet the cloth, then at close_speed_mm_s
  drift:                      # the GelSight drifts between the background frame and the grasp (LED warm-up,
    brightness: 10.0          # auto-exposure): drawn per iteration, uniform within ± these. levels, all channels
    gain: 0.08                # relative (±8 %)
    led: 8.0                  # levels, each channel (LED) on its own
    vignetting: 0.05          # relative gain change at the corners
  faults:                     # per-iteration probabilities of injected faults (0 = off)
    gripper_timeout: 0.0
    gelsight_frame_drop: 0.0
    gelsight_disconnect: 0.0
    arm_protective_stop: 0.0
    depth_missing: 0.0
