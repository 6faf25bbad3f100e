"""The paper's comparison as one command: ``edgegrasp study CONFIG.yaml --out STUDY_DIR``.

``config`` says what is compared, ``runner`` trains / dumps / scores every (variant, seed) resumably,
``tables`` writes Tables I-III, the per-run table and a bar chart.
"""

from edgegrasp.study.config import StudyConfig, load_study_config
from edgegrasp.study.runner import run_study
from edgegrasp.study.state import StudyError

__all__ = ["StudyConfig", "StudyError", "load_study_config", "run_study"]
