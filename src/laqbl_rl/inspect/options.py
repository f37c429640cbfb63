"""The operator's five answers and the detector output O each one stands for (the paper's Discussion: "a
workflow with several options and the corresponding uncertainty for the robot").

O is over the gauge's uncertain group and the null proposition, ``{normal, abnormal, null}``; the operator is
asked only on the gauge cell (:class:`~laqbl_rl.transforms.human_detector.HumanDetector`), so O(null) = 0 in
every option. The values mirror the synthetic detectors the policies were trained with: "normal" /
"abnormal" are the Expert's 0.95 / 0.05, "can't tell" is the Beginner's 0.5 / 0.5, and the two "probably"
answers sit half-way (0.75 / 0.25).

=====================  ===  =========  ===========  =======
option (``id``)        key  O(normal)  O(abnormal)  O(null)
=====================  ===  =========  ===========  =======
``normal``             1    0.95       0.05         0
``probably_normal``    2    0.75       0.25         0
``cant_tell``          3    0.50       0.50         0
``probably_abnormal``  4    0.25       0.75         0
``abnormal``           5    0.05       0.95         0
=====================  ===  =========  ===========  =======
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ANSWER_OPTIONS", "OPTION_IDS", "AnswerOption", "option_output"]


@dataclass(frozen=True)
class AnswerOption:
    id: str  #: what the page sends (``POST /api/answer {"option": id}``)
    label: str  #: the button's text
    output: dict  #: O over ``normal``, ``abnormal``, ``null``


def _o(normal: float, abnormal: float) -> dict:
    return {"normal": normal, "abnormal": abnormal, "null": 0.0}


#: the options in the page's order (keys 1..5)
ANSWER_OPTIONS = (
    AnswerOption("normal", "Normal", _o(0.95, 0.05)),
    AnswerOption("probably_normal", "Probably normal", _o(0.75, 0.25)),
    AnswerOption("cant_tell", "Can't tell", _o(0.5, 0.5)),
    AnswerOption("probably_abnormal", "Probably abnormal", _o(0.25, 0.75)),
    AnswerOption("abnormal", "Abnormal", _o(0.05, 0.95)),
)
OPTION_IDS = tuple(o.id for o in ANSWER_OPTIONS)
_BY_ID = {o.id: o for o in ANSWER_OPTIONS}


def option_output(option: str) -> dict:
    """O of ``option`` (a copy), or ``KeyError`` naming the known options."""
    if option not in _BY_ID:
        raise KeyError(f"unknown option {option!r}; choose one of {list(OPTION_IDS)}")
    return dict(_BY_ID[option].output)
