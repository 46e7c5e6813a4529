"""Evaluation: the object-wise crop/weed metric and report plots."""
from __future__ import annotations

from .metric import DEFAULT_MIN_AREA_M2, ClassScores, MetricResult, ObjectMetric, format_table

__all__ = ["DEFAULT_MIN_AREA_M2", "ClassScores", "MetricResult", "ObjectMetric", "format_table"]
