"""The proprioceptive student: DAgger distillation of the teacher (student/dagger.py).

Imports envs and teacher (envs <- teacher <- student <- train.py).
"""

from student.checkpoint import Student, load_student
from student.config import DaggerConfig, StudentNetworkConfig, StudentRun

__all__ = ["DaggerConfig", "Student", "StudentNetworkConfig", "StudentRun", "load_student"]
