"""Names the CLI offers before anything heavy is imported (torch loads only when a command runs)."""

NETWORKS = ("tactile", "video", "depth")
ARCH_NAMES = ("compact", "compact2", "vgg16", "vgg19")
PAPER_ARCH = {"tactile": "vgg19", "video": "vgg16", "depth": "vgg16"}
DEFAULT_ARCH = "compact"
GRIP_CLASSES = ("fail", "success")
GRIP_HEAD = "grip_quality"  # tactile networks: P(the touch gave good data), learnt from the reviews
COMBINE_METHODS = ("product", "mean")
SPLIT_MODES = ("random", "icra18")
MARKER_MODES = ("remove", "keep")  # tactile frames: the printed marker dots removed before the difference, or kept
DEFAULT_MARKERS = "remove"  # new models
LEGACY_MARKERS = "keep"  # a model or cache that does not say (every model before the choice)
INCLUDE_KINDS = ("explore",)  # session kinds train/eval leave out unless `--include` names them


def check_markers(markers: str) -> str:
    """`markers` if it is one of MARKER_MODES; else the one line that says what to pass."""
    from clothcli.errors import ClothError

    if markers not in MARKER_MODES:
        raise ClothError(f"--markers {markers!r}: choose {' | '.join(MARKER_MODES)}")
    return markers


def learning_kinds(include: tuple[str, ...] | list[str] = ()) -> tuple[str, ...]:
    """The session kinds learned from and measured on: collect and import, plus what `--include` adds. The
    robot's own explore trials are chosen by a depth network: left in silently, they would change what an
    evaluation measures (and include grips a depth network picked itself)."""
    from clothcli.errors import ClothError
    from clothcli.store.catalog import LEARNING_KINDS

    unknown = [k for k in include if k not in INCLUDE_KINDS]
    if unknown:
        raise ClothError(f"--include {unknown[0]!r}: choose {' | '.join(INCLUDE_KINDS)} (collect and import "
                         "sessions are always used)")
    return LEARNING_KINDS + tuple(k for k in INCLUDE_KINDS if k in include)
