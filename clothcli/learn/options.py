"""Names the CLI offers before anything heavy is imported (torch loads only when a command runs)."""

NETWORKS = ("tactile", "video", "depth")
ARCH_NAMES = ("compact", "vgg16", "vgg19")
PAPER_ARCH = {"tactile": "vgg19", "video": "vgg16", "depth": "vgg16"}
DEFAULT_ARCH = "compact"
GRIP_CLASSES = ("fail", "success")
COMBINE_METHODS = ("product", "mean")
SPLIT_MODES = ("random", "icra18")
