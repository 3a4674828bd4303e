"""The real RGB-D frames that installable packages ship, as the real-frame benchmarks use them.

- "motorcycle": Middlebury 2014 Motorcycle as scikit-image ships it (`jaxdc.data.middlebury`): a workshop,
  structured-light ground truth; its second view is the right camera of the rectified pair, at a known pose.
- "rpx": RPX's scene049 frame 185 as rpx-benchmark ships it (`jaxdc.data.rpx`): a RealSense D435 outdoors; its
  second view is the next frame of the sequence, at a pose the data does not give.

`FRAMES[name].at_size(frame, height, width)` puts either at a size as one `SizedFrame`
(`jaxdc.data.frame_resize.frame_at_size`: crop about the centre to the aspect, area-averaged colour, nearest depth).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from jaxdc.data.frame_resize import frame_at_size
from jaxdc.data.middlebury import StereoFrame, left_to_right, load_stereo_frame, pair_at_size, skimage_data_folder
from jaxdc.data.rpx import RgbdPair, load_rpx_frame, rpx_assets_folder


@dataclasses.dataclass(frozen=True)
class SizedFrame:
    """A real frame at one size: its view, a second view of the scene with the same K, the view's true depth."""

    view: np.ndarray  # (H,W,3) RGB in [0,1]
    other: np.ndarray  # (H,W,3) RGB in [0,1]
    depth: np.ndarray  # (H,W) metres, 0 = no ground truth
    K: np.ndarray  # (3,3) pixels
    T: np.ndarray | None  # (4,4) view-camera points -> other-camera points; None where the data does not know it


@dataclasses.dataclass(frozen=True)
class FrameSource:
    """Where a real frame comes from and how it is put at a size."""

    title: str  # names the frame in reports and figures
    default_folder: Callable[[], str]  # the installed package's copy of the files (InputDataError if absent)
    folder_label: str  # how reports name that copy
    package: str  # the module whose version reports record
    load: Callable[[str], StereoFrame | RgbdPair]  # folder -> the frame at its stored size
    at_size: Callable[[StereoFrame | RgbdPair, int, int], SizedFrame]


def _stereo_at_size(frame: StereoFrame, height: int, width: int) -> SizedFrame:
    left, right, depth, K = pair_at_size(frame, height, width)
    return SizedFrame(left, right, depth, K, left_to_right(frame.calibration))


def _sequence_at_size(frame: RgbdPair, height: int, width: int) -> SizedFrame:
    (view, other), depth, K = frame_at_size([frame.rgb, frame.next_rgb], frame.depth, frame.K, height, width)
    return SizedFrame(view, other, depth, K, None)


FRAMES = {
    "motorcycle": FrameSource("Middlebury 2014 Motorcycle (scikit-image's copy)", skimage_data_folder,
                              "scikit-image's `skimage/data/`", "skimage", load_stereo_frame, _stereo_at_size),
    "rpx": FrameSource("RPX scene049, frame 185 (rpx-benchmark's copy)", rpx_assets_folder,
                       "rpx-benchmark's `rpx_benchmark/guides/assets/`", "rpx_benchmark", load_rpx_frame,
                       _sequence_at_size),
}
