"""A learned event detector as a TorchRL transform: a classifier's softmax over the camera image.

``CNNDetector`` is an :class:`~laqbl_rl.transforms.event_detector.EventDetector` whose output on the
cells of the uncertain group (pipe: the gauge, ``{normal, abnormal}``) is what a classifier makes of the
observation image instead of a draw from the calibrated-confidence model; everywhere else it is the
EventDetector's: the truth with certainty on a cell with an event, ``O(null) = 1`` on an empty cell.

================================  ===================================================================
reads ``labels``                  bool [B, P]: where the agent is (which rows lie on the uncertain group)
reads ``observation``             uint8 [B, 3, H, W] (0..255) or float [B, 3, H, W] (0..1): the image
writes ``detector_output``        float32 [B, P+1]: O over P' (null last); on uncertain-group rows the
                                  group's columns are ``softmax(classifier(capture(image)))``, the
                                  others 0; rows sum to 1
writes ``detector_kind``          int64 [B]: the episode's camera conditions, :data:`CNN` (4: good) or
                                  :data:`CNN_POOR` (5: poor)
writes ``uncertain_cell``         bool [B]: as EventDetector
================================  ===================================================================

**Camera conditions** play the part of the paper's Expert / Beginner draw: each episode draws good
conditions with probability ``p_good`` (the factories pass ``p_expert``), else poor ones, and each query
is a new capture, perturbed by that condition's :class:`CaptureModel` (a small shift for the pose error,
blur, exposure, sensor noise) with this transform's generator: repeated queries of one cell give
different readings. ``capture=None``: the image as is. The detector's *confidence* is the classifier's
own, whatever the condition: a calibrated classifier is confident where the image is readable.

The classifier is any ``torch.nn.Module`` taking float images [n, 3, H, W] in [0, 1] and returning
logits [n, m] over the group's m members, in the group's order (its calibration, e.g. a temperature,
belongs inside it). It is checked with one dummy image when the transform is put on an env. This module
imports no model code: the pipe factory loads the trained detector (:mod:`laqbl_rl.detectors`) and
hands it over.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
from torchrl.data import Categorical, Composite

from .. import keys
from .event_detector import EventDetector

__all__ = ["CNN", "CNN_POOR", "CNNDetector", "CaptureModel", "GOOD_CAPTURE", "POOR_CAPTURE"]

CNN, CNN_POOR = 4, 5  #: ``detector_kind`` of the learned detector: good / poor camera conditions (after 0..3)


@dataclass(frozen=True)
class CaptureModel:
    """Per-capture image perturbations, each drawn independently per image (uniform in its range).

    ==================  =================================================================================
    ``max_shift``       integer translation in pixels, each axis in [-max_shift, max_shift], edges
                        replicated: the camera's pose error in the image plane
    ``blur_sigma``      (lo, hi): Gaussian blur's standard deviation in pixels (defocus, motion); 0: none
    ``gain``            (lo, hi): exposure, a multiplicative brightness factor
    ``noise_sigma``     (lo, hi): additive Gaussian sensor noise (image in [0, 1])
    ==================  =================================================================================

    The result is clamped to [0, 1] and quantised to 8 bits, as a camera's output. Call it with float
    images [n, 3, H, W] in [0, 1] and a ``torch.Generator`` (CPU); it returns the same shape and dtype.
    The defaults change nothing; :data:`GOOD_CAPTURE` and :data:`POOR_CAPTURE` are the two conditions.
    """

    max_shift: int = 0
    blur_sigma: tuple[float, float] = (0.0, 0.0)
    gain: tuple[float, float] = (1.0, 1.0)
    noise_sigma: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if int(self.max_shift) != self.max_shift or self.max_shift < 0:
            raise ValueError(f"CaptureModel: max_shift must be an int >= 0, got {self.max_shift!r}")
        for name in ("blur_sigma", "gain", "noise_sigma"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"CaptureModel: {name} must be a range (lo, hi) with 0 <= lo <= hi, got {(lo, hi)}")
            object.__setattr__(self, name, (float(lo), float(hi)))

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> CaptureModel:
        return cls(max_shift=int(d["max_shift"]), blur_sigma=tuple(d["blur_sigma"]), gain=tuple(d["gain"]),
                   noise_sigma=tuple(d["noise_sigma"]))

    def __call__(self, images: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"CaptureModel: images must be float [n, 3, H, W], got {tuple(images.shape)}")
        n, _, h, w = images.shape
        if n == 0:
            return images
        u = lambda lo, hi: lo + (hi - lo) * torch.rand(n, generator=generator)
        x = images
        if self.max_shift > 0:
            s = self.max_shift
            d = torch.randint(-s, s + 1, (n, 2), generator=generator)
            padded = torch.nn.functional.pad(x, (s, s, s, s), mode="replicate")
            x = torch.stack([padded[i, :, s + int(dy): s + int(dy) + h, s + int(dx): s + int(dx) + w]
                             for i, (dy, dx) in enumerate(d.tolist())])
        sigma = u(*self.blur_sigma)
        if self.blur_sigma[1] > 0:
            x = _gaussian_blur(x, sigma.to(x.device))
        x = x * u(*self.gain).to(x.device).view(n, 1, 1, 1)
        noise = torch.randn(x.shape, generator=generator).to(x.device)
        x = x + noise * u(*self.noise_sigma).to(x.device).view(n, 1, 1, 1)
        return (x.clamp(0.0, 1.0) * 255.0).round() / 255.0


#: good camera conditions: pose error, slight defocus, exposure within +-40 %, little sensor noise
GOOD_CAPTURE = CaptureModel(max_shift=3, blur_sigma=(0.0, 1.2), gain=(0.6, 1.4), noise_sigma=(0.0, 0.05))
#: poor conditions (a dark plant room: underexposed, high-gain noise, motion blur of a long exposure)
POOR_CAPTURE = CaptureModel(max_shift=3, blur_sigma=(1.2, 2.8), gain=(0.12, 0.4), noise_sigma=(0.06, 0.18))


def _gaussian_blur(x: torch.Tensor, sigma: torch.Tensor, radius: int = 3) -> torch.Tensor:
    """Separable Gaussian blur of each image [n, C, H, W] with its own sigma [n] (0: unchanged)."""
    n, c, h, w = x.shape
    t = torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device)
    s = sigma.clamp(min=1e-3).view(n, 1)
    k = torch.exp(-0.5 * (t.view(1, -1) / s) ** 2)
    k = k / k.sum(-1, keepdim=True)  # sigma ~ 0: a delta
    k = k.repeat_interleave(c, 0)  # [n*C, 2r+1]
    y = torch.nn.functional.pad(x.reshape(1, n * c, h, w), (radius, radius, radius, radius), mode="replicate")
    y = torch.nn.functional.conv2d(y, k.view(n * c, 1, 1, -1), groups=n * c)
    y = torch.nn.functional.conv2d(y, k.view(n * c, 1, -1, 1), groups=n * c)
    return y.view(n, c, h, w)


class CNNDetector(EventDetector):
    """EventDetector with a classifier's softmax as O on the uncertain group's cells (module docstring).

    Args:
        propositions: the env's proposition names, in the order of its ``labels`` columns.
        uncertain_groups: exactly one group; the classifier's outputs are its members, in this order.
        classifier: ``nn.Module``, float images [n, 3, H, W] in [0, 1] -> logits [n, len(group)].
        capture: the per-query perturbation in good conditions (:class:`CaptureModel`), or ``None``.
        poor_capture: the same in poor conditions (``None``: as ``capture``).
        p_good: probability that an episode has good camera conditions.
        image_key: the observation key with the image.
        seed: seed of this transform's generator (condition and capture draws).
    """

    def __init__(self, propositions: Sequence[str], uncertain_groups: Sequence[Sequence[str]],
                 classifier: torch.nn.Module, *, capture: CaptureModel | None = GOOD_CAPTURE,
                 poor_capture: CaptureModel | None = POOR_CAPTURE, p_good: float = 1.0,
                 image_key: str = keys.OBSERVATION, seed: int | None = None):
        super().__init__(propositions, uncertain_groups, kind="perfect", p_expert=p_good, seed=seed)
        if len(self.groups) != 1:
            raise ValueError(f"CNNDetector classifies one uncertain group, got {len(self.groups)}: {uncertain_groups}")
        if not isinstance(classifier, torch.nn.Module):
            raise TypeError(f"CNNDetector: classifier must be a torch.nn.Module, got {type(classifier).__name__}")
        for name, c in (("capture", capture), ("poor_capture", poor_capture)):
            if c is not None and not isinstance(c, CaptureModel):
                raise TypeError(f"CNNDetector: {name} must be a CaptureModel or None, got {type(c).__name__}")
        self.classifier = classifier.eval()
        self.captures = {CNN: capture, CNN_POOR: capture if poor_capture is None else poor_capture}
        self.p_good = self.p_expert
        self.image_key = image_key
        self.in_keys = [keys.LABELS, image_key]

    def _draw(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        good = torch.rand(n, generator=self.generator) < self.p_good
        return torch.ones(n), torch.where(good, CNN, CNN_POOR).long()

    def _write(self, td):
        td = super()._write(td)  # the truth everywhere (confidence 1), kind, uncertain_cell
        labels = td.get(keys.LABELS)
        members = self.groups[0].to(labels.device)
        rows = labels[:, members].any(-1).nonzero().squeeze(-1)
        if rows.numel():
            out = td.get(keys.DETECTOR_OUTPUT).clone()
            conditions = self.detector_kind[rows.cpu()]
            probs = self.probabilities(td.get(self.image_key)[rows], conditions)
            block = torch.zeros(rows.numel(), out.shape[-1], dtype=out.dtype, device=out.device)
            block[:, members] = probs.to(out.device, out.dtype)
            out[rows] = block
            td.set(keys.DETECTOR_OUTPUT, out)
        return td

    @torch.no_grad()
    def probabilities(self, images: torch.Tensor, conditions: torch.Tensor | None = None) -> torch.Tensor:
        """float [n, m]: the classifier's softmax for images [n, 3, H, W] (uint8 0..255 or float 0..1),
        after one capture draw each in its condition (int64 [n], :data:`CNN` or :data:`CNN_POOR`;
        ``None``: good)."""
        x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
        x = x.cpu().clone()
        conditions = torch.full((len(x),), CNN) if conditions is None else conditions.cpu()
        for kind, capture in self.captures.items():
            sel = (conditions == kind).nonzero().squeeze(-1)
            if capture is not None and sel.numel():
                x[sel] = capture(x[sel], self.generator)
        return torch.softmax(self.classifier(x.to(images.device)).float(), dim=-1)

    def _check_observation_spec(self, observation_spec: Composite) -> None:
        super()._check_observation_spec(observation_spec)
        spec = observation_spec.get(self.image_key, None)
        if spec is None or len(spec.shape) < 3 or spec.shape[-3] != 3:
            raise ValueError(
                f"CNNDetector reads an RGB image [B, 3, H, W] from {self.image_key!r}, but the env below it has "
                f"{None if spec is None else tuple(spec.shape)}: use it on an env whose observation is the camera "
                f"image (the pipe env, make_pipe_env(..., detector='cnn'))"
            )
        m = self.groups[0].numel()
        with torch.no_grad():
            out = self.classifier(torch.zeros(1, *spec.shape[-3:]))
        if tuple(out.shape) != (1, m):
            raise ValueError(
                f"CNNDetector: the classifier maps an image {tuple(spec.shape[-3:])} to {tuple(out.shape)}, but the "
                f"uncertain group {self._group_names()} needs logits [1, {m}]: train it for this env's images"
            )

    def _group_names(self) -> tuple[str, ...]:
        return tuple(self.propositions[i] for i in self.groups[0].tolist())

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec = super().transform_observation_spec(observation_spec)
        observation_spec[keys.DETECTOR_KIND] = Categorical(CNN_POOR + 1, shape=observation_spec.shape,
                                                           dtype=torch.int64)
        return observation_spec
