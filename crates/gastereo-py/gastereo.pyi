"""GA-Net stereo matching on numpy arrays: a built-in model, any GPU (Vulkan, Metal, DX12) or the CPU.

Images are paths (str or os.PathLike) or numpy arrays H×W (gray) or H×W×C (C = 1 to 4: gray,
gray and alpha, RGB, RGBA; alpha is dropped). uint8 and uint16 span their type's range; float32
and float64 are in 0–1, or in 0–255 where a value of either image of the pair exceeds 1.
Disparities are float32 H×W, of the left view: pixel (x, y) of the left image shows what the
right one shows at (x − d, y).

Errors: a missing file raises FileNotFoundError; a bad image, array, argument or weights file
ValueError; the GPU failing RuntimeError. Each names the file, the image or the size.
"""

import os
from typing import Callable, Literal, Optional, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
BUILTIN_MODEL: str
"""The built-in model's name, such as "gastereo-ganet1r-synthetic-8"."""

Image = Union[str, os.PathLike, npt.NDArray[np.uint8], npt.NDArray[np.uint16], npt.NDArray[np.floating]]

@overload
def infer(
    left: Image,
    right: Image,
    *,
    model: Optional[Union[str, os.PathLike]] = None,
    max_disp: Optional[int] = None,
    scale: Optional[float] = None,
    device: str = "auto",
    threads: Optional[int] = None,
    precision: str = "f32",
    confidence: Literal[False] = False,
) -> npt.NDArray[np.float32]: ...
@overload
def infer(
    left: Image,
    right: Image,
    *,
    model: Optional[Union[str, os.PathLike]] = None,
    max_disp: Optional[int] = None,
    scale: Optional[float] = None,
    device: str = "auto",
    threads: Optional[int] = None,
    precision: str = "f32",
    confidence: Literal[True],
) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
def infer(
    left: Image,
    right: Image,
    *,
    model: Optional[Union[str, os.PathLike]] = None,
    max_disp: Optional[int] = None,
    scale: Optional[float] = None,
    device: str = "auto",
    threads: Optional[int] = None,
    precision: str = "f32",
    confidence: bool = False,
) -> Union[npt.NDArray[np.float32], Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]]:
    """The disparity of the left view, H×W float32.

    model: weights (safetensors, or an official GA-Net .pth); None, the built-in model, which
        finds each pair's disparity range itself.
    max_disp: the pair's largest disparity in its pixels; overrides the range found (the built-in
        model) or the weights' own (192 for the official checkpoints).
    scale: the factor the pair is resized by before the model; None, as the range says.
    device: "auto" (a real GPU, else the native CPU backend), "gpu", "cpu" or "ref".
    threads: threads of the native CPU backend; None, one per core.
    precision: the native CPU backend's convolutions: "f32", or "bf16" (bfloat16 operands, f32
        sums; fast on CPUs with AVX-512 BF16, emulated elsewhere).
    confidence: also return each pixel's confidence, H×W float32 in [0, 1] (the share of the
        model's probability within ±2 planes of its disparity; 0 on the left border, which the
        right view does not show): the result is then the tuple (disparity, confidence).

    The model loaded for these settings is kept for later calls. The GIL is released while it
    computes, so threads run pairs at once (each on its own gastereo.Model).
    """

class Model:
    """A model loaded once and kept on its device, for many pairs.

    path: None, the built-in model; else weights (safetensors, or an official GA-Net .pth).
    The other arguments are those of gastereo.infer.
    """

    def __init__(
        self,
        path: Optional[Union[str, os.PathLike]] = None,
        *,
        max_disp: Optional[int] = None,
        scale: Optional[float] = None,
        device: str = "auto",
        threads: Optional[int] = None,
        precision: str = "f32",
    ) -> None: ...
    @overload
    def infer(self, left: Image, right: Image, *, confidence: Literal[False] = False) -> npt.NDArray[np.float32]: ...
    @overload
    def infer(
        self, left: Image, right: Image, *, confidence: Literal[True]
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]: ...
    def infer(
        self, left: Image, right: Image, *, confidence: bool = False
    ) -> Union[npt.NDArray[np.float32], Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]]:
        """The disparity of the left view, H×W float32, or with confidence=True the tuple
        (disparity, confidence) (inputs as gastereo.infer takes them)."""
    @property
    def arch(self) -> str:
        """"ganet-1r", "ganet-deep", "ganet11" or "ganet-1"."""
    @property
    def max_disp(self) -> int:
        """The largest disparity it covers, in the pair's pixels (the built-in model may run a
        pair whose range it finds with more)."""
    @property
    def device(self) -> str:
        """Where it runs: the GPU adapter's name, "native CPU (N threads)" or "CPU reference"."""
    @property
    def metadata(self) -> dict[str, str]:
        """What the weights record of themselves: name, training, settings."""
    @property
    def name(self) -> str:
        """"the built-in gastereo-…" or the weights' path."""
    @property
    def last_run(self) -> Optional[str]:
        """How the last pair ran, e.g. "range found 0–82 px (…), run at 1.75× (192 there)"."""

def read_disparity(path: Union[str, os.PathLike]) -> npt.NDArray[np.float32]:
    """A disparity map from .pfm, .exr, .png (KITTI: d·256, 0 = unknown, read as 0) or .npy."""

def write_disparity(path: Union[str, os.PathLike], disparity: npt.NDArray[np.floating]) -> None:
    """Writes an H×W map, whole or not at all; the format follows the extension (.pfm, .exr,
    .png as KITTI's 16-bit d·256, .npy)."""

def colorize(disparity: npt.NDArray[np.floating], max_disp: Optional[float] = None) -> npt.NDArray[np.uint8]:
    """The map in the KITTI colours, H×W×3 uint8; max_disp tops the scale (None: the largest
    finite disparity); non-finite disparities are black."""

def devices() -> list[dict[str, object]]:
    """Where models can run, best first: dicts with "device" ("gpu", "cpu" or "ref"), "name",
    "type", "backend", "driver" and "threads" (the CPU backends')."""

def adapt(
    pairs: Optional[Union[str, os.PathLike]],
    output: Union[str, os.PathLike],
    *,
    model: Optional[Union[str, os.PathLike]] = None,
    steps: Optional[int] = None,
    minutes: Optional[float] = None,
    lr: Optional[float] = None,
    seed: int = 0,
    device: str = "auto",
    threads: Optional[int] = None,
    precision: str = "f32",
    resume: bool = False,
    progress: Optional[Callable[[int, int, float], object]] = None,
) -> Model:
    """Adapts the built-in model (or `model`) to your own unlabeled pairs, self-supervised, as
    `gastereo adapt` does, and returns the adapted Model (written to `output`, safetensors).

    pairs: a list file of LEFT RIGHT lines, or a folder of Middlebury scenes (im0.png, im1.png),
    KITTI's image_2 and image_3, or left/ and right/ folders of images with the same names; ground
    truth is never read. None with resume=True, which continues the run kept beside `output`
    (its folder named as it with `.run`). steps: the run's total (200); minutes: a time limit;
    lr: the rate (3e-5). progress(step, steps, loss) is called after each step; Ctrl-C stops the
    run after a checkpoint, then raises KeyboardInterrupt.
    """
