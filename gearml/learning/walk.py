"""The one walk through a gearml model: the estimators inside an estimator, outermost first.

A gearml model nests estimators: a ``Pipeline``'s steps, a :class:`~gearml.learning.models.GroupedGridSearch`
(``Pipeline([("tune", search)])``), a :class:`~gearml.learning.ensemble.SoftVoteClassifier` of member
pipelines, the :class:`~gearml.features.conditioned.ConditionAwareFeatures` around a
:class:`~gearml.features.FeatureExtractor` and the extractor's families. :func:`children` gives the
estimators directly inside one, :func:`find` the outermost ones of given types anywhere inside. Every
place that looks into a model (the exported model's checks, the logged feature count, the inner
searches of an experiment, a fold's ranking) goes through these two.

``fitted=True`` (the default) walks what predicts: a fitted search's ``best_estimator_`` instead of its
template, a fitted ensemble's ``estimators_`` instead of its templates, the fitted extractor and
families; ``fitted=False`` walks the templates of an unfitted model.
"""

from __future__ import annotations

__all__ = ["children", "find"]


def children(estimator, *, fitted: bool = True) -> list:
    """The estimators directly inside ``estimator``, in order (see the module docstring)."""
    if fitted:
        if hasattr(estimator, "best_estimator_"):  # a fitted search: the refitted best candidate predicts
            return [estimator.best_estimator_]
        if hasattr(estimator, "estimators_"):  # a fitted ensemble: its fitted members
            return list(estimator.estimators_)
        if hasattr(estimator, "extractor_"):  # fitted condition-aware features: the fitted extractor
            return [estimator.extractor_]
        if hasattr(estimator, "families_"):  # a fitted extractor: its families, channel by channel
            return [family for families in estimator.families_.values() for family in families]
    if not hasattr(estimator, "get_params"):
        return []
    nested = []
    for value in estimator.get_params(deep=False).values():  # one level: never a search's candidates
        if isinstance(value, list | tuple):  # a pipeline's steps, an ensemble's (name, estimator) pairs
            nested += [v[1] if isinstance(v, tuple) and len(v) == 2 else v for v in value]
        else:
            nested.append(value)
    return [v for v in nested if hasattr(v, "get_params")]


def find(estimator, types: type | tuple[type, ...], *, fitted: bool = True) -> list:
    """The estimators of ``types`` in ``estimator`` (itself included), outermost first in step order, not
    looking inside those found."""
    found, stack = [], [estimator]
    while stack:
        current = stack.pop()
        if isinstance(current, types):
            found.append(current)
            continue
        stack += reversed(children(current, fitted=fitted))
    return found
