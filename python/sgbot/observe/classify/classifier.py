"""``InstanceClassifier``: the class of each instance mask of a frame, from its own pixels at full
resolution.

    from sgbot.observe.classify import InstanceClassifier
    clf = InstanceClassifier()                        # the shipped python/sgbot/weights/classifier.pt
    clf.classify(frame, [mask_1, mask_2])             # [("fork", 0.99), ("plate", 0.97)]

Each mask becomes a canonical patch and size features (:mod:`sgbot.observe.classify.patches`);
the frame's patches run through the network as one batch.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from sgbot.base.checks import as_int
from sgbot.base.threads import torch_threads
from sgbot.observe.classify.net import bf16_supported, fuse_for_inference
from sgbot.observe.classify.patches import extract_patch, opencv_threads
from sgbot.observe.classify.views import net_input, render
from sgbot.observe.classify.weights import load_file, load_net, shipped_weights

__all__ = ["InstanceClassifier", "frame_arrays"]


def frame_arrays(frame: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb, depth, K)`` of a frame-like object, checked: (H, W, 3) uint8, (H, W) float32 metres
    (0 / NaN = none), (3, 3) float64 with positive focal lengths.

    Raises:
        ValueError: naming ``frame.rgb``, ``frame.depth`` or ``frame.K``.
    """
    for name in ("rgb", "depth", "K"):
        if getattr(frame, name, None) is None:
            raise ValueError(f"frame.{name}: missing (a frame needs rgb, depth and K)")
    rgb = np.asarray(frame.rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            f"frame.rgb: expected an (H, W, 3) uint8 image, got shape {rgb.shape} dtype {rgb.dtype}"
        )
    depth = np.asarray(frame.depth)
    if depth.ndim != 2 or depth.dtype.kind != "f":
        raise ValueError(
            f"frame.depth: expected an (H, W) float image in metres, got {depth.shape} {depth.dtype}"
        )
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"frame.depth: its size {depth.shape} differs from frame.rgb's {rgb.shape[:2]}")
    K = np.asarray(frame.K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"frame.K: expected a finite (3, 3) matrix, got shape {K.shape}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"frame.K: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    return rgb, depth.astype(np.float32, copy=False), K


class InstanceClassifier:
    """The class of each instance of a frame (module docstring).

    Args:
        weights: a weights file of :func:`~sgbot.observe.classify.train.train_classifier`;
            ``None``: the shipped ``python/sgbot/weights/classifier.pt``.
        num_threads: torch and OpenCV threads while classifying (restored after each call).
        bf16: run the network under bfloat16 autocast, as it was trained (``None``: where the CPU
            has bf16 instructions (AVX512-BF16 / AMX), about twice as fast; else float32).

    Attributes:
        classes: the object classes in the head's order (11 tableware classes and ``obstacle``).
        patch: the patch geometry the weights were trained with.

    Raises:
        ValueError: naming the argument: a missing or foreign weights file, a bad thread count.
    """

    def __init__(
        self, weights: str | os.PathLike[str] | None = None, *, num_threads: int = 1, bf16: bool | None = None
    ) -> None:
        self.path = shipped_weights() if weights is None else weights
        self.num_threads = as_int(num_threads, "num_threads", minimum=1)
        if bf16 is not None and not isinstance(bf16, bool):
            raise ValueError(f"bf16: expected True, False or None, got {bf16!r}")
        self.bf16 = bf16_supported() if bf16 is None else bf16
        doc = load_file(self.path, argument="weights")
        self.meta: dict[str, Any] = dict(doc.get("meta", {}))
        with torch_threads(self.num_threads):
            net, self.patch = load_net(doc, argument="weights")
            self.net = fuse_for_inference(net).to(memory_format=torch.channels_last)
        self.classes: tuple[str, ...] = tuple(net.config.classes)

    def __repr__(self) -> str:
        return f"InstanceClassifier({str(self.path)!r}, {len(self.classes)} classes)"

    def _inputs(self, frame: Any, masks: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        """The network's inputs (N, C, h, w) and size features (N, S) of the masks, checked."""
        rgb, depth, K = frame_arrays(frame)
        inputs, scalars = [], []
        for i, m in enumerate(masks):
            mask = np.asarray(m)
            if mask.shape != depth.shape or mask.dtype != np.bool_:
                raise ValueError(
                    f"masks[{i}]: expected an (H, W) = {depth.shape} bool mask, got shape {mask.shape} dtype {mask.dtype}"
                )
            patch = extract_patch(rgb, depth, K, mask, self.patch)
            view = render(patch, self.patch) if patch is not None else None
            if view is None:
                raise ValueError(f"masks[{i}]: the mask is empty (nothing to classify)")
            inputs.append(net_input(view))
            scalars.append(view.scalars)
        return np.stack(inputs), np.stack(scalars)

    def probabilities(self, frame: Any, masks: Sequence[np.ndarray]) -> np.ndarray:
        """(N, len(classes)) float32 class probabilities of the N masks (rows sum to 1).

        Raises:
            ValueError: naming ``frame.<attribute>`` or ``masks[i]``: a malformed frame, a mask of
                another size or type, an empty mask.
        """
        if isinstance(masks, np.ndarray) and masks.ndim == 2:
            raise ValueError(
                "masks: expected a sequence of (H, W) bool masks, got one (H, W) array (wrap it in a list)"
            )
        if not isinstance(masks, (Sequence, np.ndarray)) or isinstance(masks, (str, bytes)):
            raise ValueError(f"masks: expected a sequence of (H, W) bool masks, got {type(masks).__name__}")
        if len(masks) == 0:
            frame_arrays(frame)
            return np.zeros((0, len(self.classes)), dtype=np.float32)
        with opencv_threads(self.num_threads):
            x, s = self._inputs(frame, masks)
        autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16)
        with torch_threads(self.num_threads), torch.no_grad(), autocast:
            logits = self.net(
                torch.from_numpy(x).contiguous(memory_format=torch.channels_last), torch.from_numpy(s)
            )
            probs = torch.softmax(logits.float(), dim=1)
        return np.ascontiguousarray(probs.numpy(), dtype=np.float32)

    def classify(self, frame: Any, masks: Sequence[np.ndarray]) -> list[tuple[str, float]]:
        """``[(class, confidence in [0, 1])]``, one per mask in order: the most probable class and
        its probability.

        Args:
            frame: anything with ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (0 / NaN =
                none) and ``K`` (3, 3).
            masks: (H, W) bool masks of instances in that frame.

        Raises:
            ValueError: as :meth:`probabilities`.
        """
        probs = self.probabilities(frame, masks)
        best = probs.argmax(axis=1) if len(probs) else np.zeros(0, dtype=np.int64)
        return [(self.classes[int(k)], float(probs[i, k])) for i, k in enumerate(best)]
