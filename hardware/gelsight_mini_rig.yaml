# The paper's rig with a GelSight Mini as the tactile finger (the sensor labs buy today) in place of the
# Fingertip GelSight: everything but `devices.tactile` is hardware/paper_rig.yaml (see its comments).
# Check it with `clothcli rig check --rig hardware/gelsight_mini_rig.yaml` (moves nothing), record the Mini's
# background with `clothcli calibrate gelsight --rig hardware/gelsight_mini_rig.yaml`, then collect.
# The simulator has a Mini too, on the Mini's real calibration: `model: gelsight_mini` under a sim tactile.
#
# World frame: x-y is the table plane, z up, table surface at z = 0, metres; angles in radians.
name: gelsight-mini-rig
workspace:                    # every TCP target must lie in this box (world frame, metres)
  x_m: [-0.40, 0.40]
  y_m: [-0.35, 0.35]
  z_m: [0.0, 0.40]
limits:                       # every command is checked against these before it is sent
  max_speed_m_s: 0.25         # linear TCP speed of any move, m/s
  max_accel_m_s2: 1.0         # linear TCP acceleration, m/s^2
  max_grip_force_n: 40.0      # N; the WSG 50 can do 80 N: keep the gel well below what it can take
  max_gripper_speed_mm_s: 420.0  # finger speed, mm/s (the WSG 50's maximum)
  max_width_mm: 110.0         # opening, mm (the WSG 50's stroke)
procedure:                    # the gripping iteration (see hardware/sim.yaml for every field)
  safe_height_m: 0.15         # TCP height between grips, m
  approach_speed_m_s: 0.10    # m/s
  descent_speed_m_s: 0.005    # the paper's 5 mm/s descent, m/s
  accel_m_s2: 0.3             # m/s^2
  descent_below_top_m: 0.012  # how far below the wrinkle's top the fingertips go, m
  min_tcp_height_m: 0.004     # never lower than this above the table, m
  open_width_mm: 60.0         # pre-grip opening, mm
  close_speed_mm_s: 5.0       # slow, even closure (the WSG 50's slowest finger speed), mm/s
  grip_force_threshold_n: 20.0  # closure stops at this force, N
  max_frames: 50              # give up a closure after this many GelSight frames (2 s at 25 fps)
  max_consecutive_faults: 3   # stop the session after this many faulted iterations in a row
devices:
  arm:
    driver: ur_rtde           # needs the optional extra: pip install 'clothcli[ur]'
    host: 192.168.1.10        # the controller's IP address (RTDE port 30004 is fixed)
    frequency_hz: 125         # RTDE rate, Hz (a CB3 UR5 streams at most 125 Hz; e-Series 500)
    timeout_s: 3.0            # s: handshake replies, first data, longest gap in the data stream
    base_in_world:            # the robot base in the world frame; its z axis must be vertical
      x_m: 0.0                # m
      y_m: 0.55               # m: base behind the table, opposite the camera
      z_m: 0.0                # m: base flange height above the table surface
      yaw_rad: -1.5707963     # rad: base x axis heading in the world frame
    tcp_offset: [0.0, 0.0, 0.21, 0.0, 0.0, 0.0]  # flange -> fingertip centre [x, y, z m, rx, ry, rz rad];
                              # measure yours with the Mini in its finger mount
    max_tilt_deg: 5.0         # deg: refuse a TCP pose tilted more than this from pointing down
    stop_decel_m_s2: 2.0      # m/s^2: deceleration of stop()
  gripper:
    driver: wsg50             # the WSG 50's native binary command set over TCP
    host: 192.168.1.20        # the gripper's IP address
    port: 1000                # TCP port (the WSG 50's default)
    connect_timeout_s: 2.0    # s
    reply_timeout_s: 1.0      # s: longest wait for a reply to a command
    motion_timeout_s: 30.0    # s: longest wait for a motion's final reply
    homing_direction: default # default | positive | negative
    home_on_connect: true     # an unreferenced gripper is homed right after connecting, through the safety gate
  tactile:
    driver: opencv            # the GelSight Mini is a UVC camera: OpenCV over V4L2
    source: /dev/v4l/by-id/usb-GelSight_Inc_GelSight_Mini_R0B_2DDZ-43PB-video-index0  # yours: ls /dev/v4l/by-id/
    sensor_id: gsmini-2DDZ-43PB  # the Mini's serial (on its label and in its USB name); new gel: new id
    fourcc: MJPG              # compressed: uncompressed, the full sensor at 25 fps is ~400 MB/s, more than USB carries
    width: 3280               # pixels: the Mini's full sensor, as GelSight's own SDK opens it ...
    height: 2464              # pixels
    fps: 25.0                 # ... at 25 frames per second
    crop_fraction: 0.15       # of width and height, cut off each side: the dark rim outside the gel (the SDK's 15 %)
    output_width: 320         # pixels recorded: the crop area-averaged to 320 x 240, the SDK's working size
    output_height: 240        # (0.0634 mm per pixel there, GelSight's figure for the Mini)
    warmup_frames: 25         # frames discarded after opening (1 s: auto exposure and white balance settle)
    timeout_s: 2.0            # s: longest wait for one frame
    background: calibration/gsmini-2DDZ-43PB_background.png  # `clothcli calibrate gelsight` writes it
  depth:
    driver: replay            # here the Kinect 2 reaches clothcli through files: iai_kinect2's bridge (ROS)
    frames: kinect2/depth     # saves 16-bit PNG depth (mm) here, relative to this file;
    latest: true              # each read takes the newest frame ...
    max_age_s: 1.0            # ... and refuses one older than this, s
    depth_unit_m: 0.001       # m per PNG count (the Kinect 2 reports millimetres)
    K:                        # Kinect 2 depth intrinsics (512 x 424), pixels: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
      - [365.0, 0.0, 256.0]
      - [0.0, 365.0, 212.0]
      - [0.0, 0.0, 1.0]
    T_cam_to_world:           # T_K2W: Kinect (OpenCV axes: x right, y down, z forward) -> world, metres.
      - [1.000000, 0.000000, 0.000000, 0.000000]   # 1.06 m above the table, tilted 23.5 degrees,
      - [0.000000, -0.917060, 0.398749, -0.460901]  # optical axis through the world origin
      - [0.000000, -0.398749, -0.917060, 1.060000]
      - [0.000000, 0.000000, 0.000000, 1.000000]
