"""pydantic request and response models of the REST API, layered Base / Create / Public."""

from .common import ErrorPublic
from .jobs import (
    EvaluateJobCreate,
    JobCreate,
    JobPublic,
    JobsPublic,
    StudyCustomJobCreate,
    StudyNamedJobCreate,
    TrainConfigJobCreate,
    TrainPresetJobCreate,
)
from .meta import HealthPublic, PresetsPublic, StudiesPublic, StudyPublic
from .runs import ComparePublic, CurvePublic, EvaluationPublic, RunDetail, RunPublic, RunsPublic
from .specs import AgentIn, ConfigIn, EvaluationIn, LearnerIn, ScenarioIn, TeamIn

__all__ = ["AgentIn", "ComparePublic", "ConfigIn", "CurvePublic", "ErrorPublic", "EvaluateJobCreate",
           "EvaluationIn", "EvaluationPublic", "HealthPublic", "JobCreate", "JobPublic", "JobsPublic", "LearnerIn",
           "PresetsPublic", "RunDetail", "RunPublic", "RunsPublic", "ScenarioIn", "StudiesPublic",
           "StudyCustomJobCreate", "StudyNamedJobCreate", "StudyPublic", "TeamIn", "TrainConfigJobCreate",
           "TrainPresetJobCreate"]
