"""The paper's comparison as one command: ``edgegrasp study CONFIG.yaml --out STUDY_DIR``.

``config`` says what is compared, ``runner`` trains / dumps / scores every (variant, seed) resumably,
``tables`` writes Tables I-III, the per-run table and a bar chart.
"""

from edgegrasp.study.config import StudyConfig, load_study_config
from edgegrasp.study.runner import StudyError, run_study

__all__ = ["StudyConfig", "StudyError", "load_study_config", "run_study"]
