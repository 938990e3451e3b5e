"""The four simulated devices, a driver family like any other: `driver: sim` (fields: sim/rig_config.py).

All four share one World, which the family keeps in `context.shared["world"]` (the registry never looks
there) and whose virtual clock becomes the rig's time base, so a real gripper among simulated sensors stamps
its readings on the same clock. They implement the rig Protocols exactly, so the collection procedure cannot
tell them from real ones. Nothing sleeps: motions and frames advance the world's virtual clock. Faults (see
faults.py) are raised here, at the moment the real device would fail.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from clothcli.rig.device import DeviceDriver
from clothcli.rig.protocols import ArmState, DepthFrame, DeviceInfo, GripperMotion, GripperReading, Pose, TactileFrame
from clothcli.rig.registry import RigContext, register
from clothcli.sim.faults import DeviceTimeout, ProtectiveStop, SensorDisconnected
from clothcli.sim.rig_config import SIM_DRIVER, SimArmConfig, SimDepthConfig, SimGripperConfig, SimTactileConfig
from clothcli.sim.world import World


def shared_world(context: RigContext) -> World:
    """The rig's one World, made by the first simulated device built; its clock becomes the rig's."""
    world = context.shared.get("world")
    if world is None:
        world = World(context.config, context.garment_id, context.garment_seed, context.seed)
        context.shared["world"] = world
        context.use_clock(lambda: world.clock_s)
    return world


class _SimDevice(DeviceDriver):
    kind = ""
    model = ""

    def __init__(self, config: Any, world: World):
        super().__init__(config)
        self.world = world
        self.connected = False

    @property
    def where(self) -> str:
        return f"sim {self.kind}"

    @property
    def is_connected(self) -> bool:
        return self.connected

    def _open(self) -> None:
        self.connected = True

    def _drop(self) -> None:
        self.connected = False

    def _need_connection(self) -> None:
        self.require_connected()

    def info(self) -> DeviceInfo:
        return DeviceInfo(self.kind, "sim", self.model, "1", self.world.describe())

    def begin_iteration(self, iteration_index: int) -> None:
        self.world.begin_iteration(iteration_index, self.kind)


class SimArm(_SimDevice):
    kind, model = "arm", "simulated UR5"

    def __init__(self, spec: Any, world: World):
        super().__init__(spec, world)
        self._stopped = False

    def tcp_pose(self) -> Pose:
        self._need_connection()
        return self.world.arm_pose

    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        self._need_connection()
        self._stopped = False  # the driver unlocks a protective stop before the next move
        start = self.world.arm_pose
        safe_z = self.world.config.procedure.safe_height_m
        if self.world.faults.protective_stop and target.z_m < start.z_m and target.z_m < safe_z:
            self.world.faults.protective_stop = False
            halfway = Pose((start.x_m + target.x_m) / 2, (start.y_m + target.y_m) / 2, (start.z_m + target.z_m) / 2,
                           target.yaw_rad)
            self.world.move_arm(halfway, speed_m_s, accel_m_s2)
            self._stopped = True
            raise ProtectiveStop("sim arm: protective stop during the descent (simulated collision)")
        self.world.move_arm(target, speed_m_s, accel_m_s2)

    def stop(self) -> None:
        self._need_connection()

    def state(self) -> ArmState:
        if not self.connected:
            return ArmState(False, "disconnected")
        if self._stopped:
            return ArmState(True, "protective_stop", True, "simulated collision")
        return ArmState(True, "running")


class SimGripper(_SimDevice):
    kind, model = "gripper", "simulated WSG 50"
    move_force_n = None  # plain moves push on nothing: position control
    HOMING_SPEED_MM_S = 100.0

    def __init__(self, spec: Any, world: World):
        super().__init__(spec, world)
        self._timed_out = False

    @property
    def homing_motion(self) -> GripperMotion:
        """What home() does, for the safety gate: open to the rig's widest opening at 100 mm/s."""
        return GripperMotion(self.world.config.limits.max_width_mm, self.HOMING_SPEED_MM_S)

    def _clear(self) -> None:
        self._timed_out = False
        self.world.faults.gripper_timeout_after_s = None

    def home(self) -> None:
        self._need_connection()
        self._clear()
        motion = self.homing_motion
        self.world.open_gripper(motion.width_mm, motion.speed_mm_s)

    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        self._need_connection()
        self._clear()
        self.world.open_gripper(width_mm, speed_mm_s)

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        self._need_connection()
        self.world.begin_closure(speed_mm_s, force_limit_n)

    def read(self) -> GripperReading:
        self._need_connection()
        world = self.world
        delay = world.faults.gripper_timeout_after_s
        reading = world.gripper_reading()
        if world.closure is not None and delay is not None:
            # it stops answering `delay` into the closure, or at its end if the fingers stop sooner (a miss)
            self._timed_out |= world.clock_s - world.closure.start_s >= delay or not reading.moving
        if self._timed_out:
            raise DeviceTimeout("sim gripper: no answer within the timeout during the closure")
        return reading

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        self.move_to(width_mm, speed_mm_s)

    def stop(self) -> None:
        self._need_connection()
        self._clear()
        self.world.stop_gripper()


class SimTactile(_SimDevice):
    kind, model = "tactile", "simulated GelSight"

    def __init__(self, spec: Any, world: World):
        super().__init__(spec, world)
        self.fps = world.fps
        self.sensor_id = world.sensor_id
        self._disconnected_iteration: int | None = None

    def connect(self) -> None:
        super().connect()
        self._disconnected_iteration = None

    def read(self) -> TactileFrame:
        self._need_connection()
        world = self.world
        if self._disconnected_iteration == world.iteration_index:
            raise SensorDisconnected("sim GelSight: the camera stream is gone")
        plan = world.faults
        upcoming = world.closure_frames + 1 if world.closure is not None else None
        if plan.disconnect_at_frame is not None and upcoming is not None and upcoming >= plan.disconnect_at_frame:
            self._disconnected_iteration = world.iteration_index
            raise SensorDisconnected("sim GelSight: the camera stream is gone")
        lost = 0
        while upcoming is not None and upcoming + lost in plan.dropped_frames:
            lost += 1
        image, time_s = world.tactile_frame(extra_periods=lost)
        return TactileFrame(image, time_s)


class SimDepth(_SimDevice):
    kind, model = "depth", "simulated Kinect 2"

    def __init__(self, spec: Any, world: World):
        super().__init__(spec, world)
        self._missed_iteration: int | None = None

    def read(self) -> DepthFrame:
        self._need_connection()
        world = self.world
        if world.faults.depth_missing and self._missed_iteration != world.iteration_index:
            self._missed_iteration = world.iteration_index
            raise DeviceTimeout("sim depth camera: no frame within the timeout")
        depth = world.depth_image()
        world.clock_s += 1.0 / 30.0
        return DepthFrame(depth, world.K.copy(), world.T_cam_to_world.copy(), world.rgb_image(), world.clock_s)


def _builder(device_class: type) -> Callable[[Any, RigContext], _SimDevice]:
    return lambda config, context: device_class(config, shared_world(context))


for _kind, _config, _device in (("arm", SimArmConfig, SimArm), ("gripper", SimGripperConfig, SimGripper),
                                ("tactile", SimTactileConfig, SimTactile), ("depth", SimDepthConfig, SimDepth)):
    register(_kind, SIM_DRIVER, _config, simulated=True)(_builder(_device))
