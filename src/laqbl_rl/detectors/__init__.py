"""A learned camera detector for the pipe scene's gauge (issue #12, part 3; beyond the paper, whose
Discussion names edge-AI detectors built from softmax classifiers).

===============================  =======================================================================
:mod:`.model`                    ``GaugeCNN``: a small CNN, image [n, 3, 60, 80] -> logits over
                                 {normal, abnormal}, its temperature inside. Plain torch.
:mod:`.checkpoint`               ``save_detector`` / ``load_detector``: weights-only checkpoints
                                 (``torch.load(weights_only=True)``) with their metadata; bad files
                                 raise :class:`DetectorCheckpointError` naming the fix. Plain torch.
:mod:`.calibration`              accuracy, expected calibration error, reliability bins, temperature
                                 scaling. Plain torch.
:mod:`.dataset`                  renders the hand camera over the gauge cell with perturbations (camera
                                 pose, lighting, needle angle), cached under ``runs/``; imports the pipe
                                 scene (ManiSkill) when it renders.
:mod:`.train`                    the training loop (cross-entropy, capture perturbations on the fly).
===============================  =======================================================================

The plain-torch modules sit with the transforms (the pipe factory loads a checkpoint and hands the
module to :class:`~laqbl_rl.transforms.cnn_detector.CNNDetector`); :mod:`.dataset` and :mod:`.train` are
tools on top of the env, used by ``scripts/train_cnn_detector.py``. This ``__init__`` imports neither.
"""

from .checkpoint import DetectorCheckpointError, load_detector, save_detector
from .model import GaugeCNN

__all__ = ["DetectorCheckpointError", "GaugeCNN", "load_detector", "save_detector"]
