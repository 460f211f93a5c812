"""The commands that make the imagination's model files, named in one place for every error message
(no torch here: the pipeline and the evaluation quote them without loading the models)."""

from __future__ import annotations

__all__ = ["TRAIN_ALL_HINT", "hint"]

_TRAIN_HINT = {
    "atlas-shape": "sgbot train atlas --data DATASET",
    "atlas-prior": "sgbot train prior --data DATASET",
    "graph": "sgbot train graph --data DATASET",
    "graph-dummy": "sgbot train graph --variant dummy --data DATASET",
}
#: The whole recipe (every model and the export): the hint when no single model is meant.
TRAIN_ALL_HINT = "sgbot train all --data DATASET --out OUT"


def hint(kind: str) -> str:
    """The command that (re)makes a file of ``kind``."""
    return _TRAIN_HINT.get(kind, TRAIN_ALL_HINT)
