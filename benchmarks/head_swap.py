"""Which half of a distilled student loses the teacher's performance: its latent estimate or its policy head?

Writes a student checkpoint whose encoder is the given student's and whose head is its teacher's policy MLP
(the weights the head was initialised from when `network.head_from_teacher`), so that `train.py eval` can
compare the three on the same episodes:

    python benchmarks/head_swap.py --student checkpoints/student --out runs/head_swap
    python train.py eval --policy checkpoints/teacher checkpoints/student runs/head_swap --workers 2

If the swapped checkpoint does better than the student, fitting the head drifted it away from the teacher's
controller (see `network.freeze_head`); if worse, the head learned to compensate for the encoder's errors.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parents[1]))  # the repo root (no install needed)
from student import checkpoint as student_ckpt  # noqa: E402
from student import networks  # noqa: E402
from teacher import checkpoint as teacher_ckpt  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--student", required=True, help="a DAgger or BC student checkpoint directory")
    parser.add_argument("--teacher", default="checkpoints/teacher", help="the teacher it was distilled from")
    parser.add_argument("--out", required=True, help="where the swapped checkpoint goes")
    args = parser.parse_args()
    try:
        student = student_ckpt.load_student(args.student)
        teacher = teacher_ckpt.load_teacher(args.teacher)
    except teacher_ckpt.CheckpointError as e:
        raise SystemExit(f"head_swap: {e}") from None
    if teacher.run != student.teacher_run:
        raise SystemExit(f"head_swap: {args.teacher} is not the teacher {args.student} was distilled from")
    weights = networks.with_teacher_head(student.params.network, teacher.params)
    metrics = json.loads((pathlib.Path(args.student) / "metrics.json").read_text())
    metrics["head_swap"] = f"encoder of {args.student}, head of {args.teacher}"
    path = student_ckpt.save(
        pathlib.Path(args.out), student.run, student.teacher_run, student.params.replace(network=weights), metrics
    )
    print(f"wrote {path}: the encoder of {args.student} with the policy head of {args.teacher}")


if __name__ == "__main__":
    main()
