"""The exercise cells of notebooks 01 and 02 that hand the learner a scaffold (the loop of Alg. 2's
line 6, M(s_i, a_i, g_j) and the indicator for Eq. (6) with the first-reach value, the normalised
inputs, the target actor's action and Q-bar of Eq. (3)'s target) and ask for the idea: with their solution lines replaced by a typical wrong answer, the
check fails; with the written-out solution, it passes."""
import nbformat
import numpy as np
import pytest
import torch

from esm_lite import editions, exercises


def exercise_cell(notebook: str, name: str) -> str:
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    cells = [c for c in nbformat.read(path, as_version=4).cells if "exercise" in editions.tags(c)]
    return next(c.source for c in cells if f"def {name}(" in c.source)


def filled(notebook: str, name: str, answer: str | None = None):
    """The exercise's function with its solution block as written (``answer`` None) or replaced by
    ``answer`` (lines at the block's indentation), as a learner would fill the student edition's stub."""
    source = exercise_cell(notebook, name)
    if answer is not None:
        lines, out, inside = source.split("\n"), [], False
        for line in lines:
            if line.strip() == editions.BEGIN:
                indent = line[: len(line) - len(line.lstrip())]
                out += [indent + a for a in answer.strip("\n").split("\n")]
                inside = True
            elif line.strip() == editions.END:
                inside = False
            elif not inside:
                out.append(line)
        source = "\n".join(out)
    namespace = {"np": np, "torch": torch}
    exec(source, namespace)
    return namespace[name]


def test_the_scaffolds_leave_the_learner_only_the_idea():
    for notebook, name, most in (("01", "my_select_diverse", 1), ("01", "my_first_reach_scores", 2),
                                 ("02", "my_bootstrap_target", 2)):
        source = exercise_cell(notebook, name)
        block = source.split(editions.BEGIN)[1].split(editions.END)[0]
        code = [line for line in block.split("\n") if line.strip()]
        assert len(code) <= most, f"{name}: the solution block should be the idea alone, not {len(code)} lines"


def test_select_diverse_scaffold():
    exercises.check_select_diverse(filled("01", "my_select_diverse"))
    exercises.check_select_diverse(filled("01", "my_select_diverse", "to_U = F[U].max(axis=0)"))  # F is symmetric
    wrong = ("to_U = F[:, U].min(axis=1)",          # the literal reading: least similar to SOME member
             "to_U = F[:, U].mean(axis=1)",         # the mean similarity to U
             "to_U = F[:, U[-1]].copy()",           # the last member only
             "to_U = -F[:, U].max(axis=1)")         # the nearest row first (Prim's order)
    for answer in wrong:
        with pytest.raises(AssertionError):
            exercises.check_select_diverse(filled("01", "my_select_diverse", answer))


def test_first_reach_scores_scaffold():
    exercises.check_first_reach_scores(filled("01", "my_first_reach_scores"))
    right = ("Q_UG = (M_UG - at_goal) / (gamma * M[candidates, candidates])", "return Q_UG.sum(axis=0)")
    wrong = (("Q_UG = M_UG / (gamma * M[candidates, candidates])", right[1]),            # the visit at time 0 kept
             ("Q_UG = (M_UG - at_goal) / M[candidates, candidates]", right[1]),           # no discount
             ("Q_UG = (M_UG - at_goal) / (gamma * M[s_U, s_U][:, None])", right[1]),      # the start's diagonal
             ("Q_UG = (M_UG - 1.0) / (gamma * M[candidates, candidates])", right[1]),     # the indicator everywhere
             (right[0], "return Q_UG.mean(axis=0)"),                                      # the mean over U
             (right[0], "return Q_UG.sum(axis=1)"))                                       # summed over the goals
    for answer in wrong:
        with pytest.raises(AssertionError):
            exercises.check_first_reach_scores(filled("01", "my_first_reach_scores", "\n".join(answer)))


def test_bootstrap_target_scaffold():
    exercises.check_bootstrap_target(filled("02", "my_bootstrap_target"))
    pieces = {"x1": 'x1 = states["next_obs" if phi_state == "current" else "next2_obs"]',
              "y": "return (r + gamma * (1.0 - r) * q_bar(x1)).clamp(0.0, 1.0)"}
    mistakes = (("x1", 'x1 = states["next2_obs" if phi_state == "current" else "next_obs"]'),   # the readings swapped
                ("x1", 'x1 = states["next_obs"]'),                                             # s' under both readings
                ("x1", 'x1 = states["next2_obs"]'),                                            # s'' under both readings
                ("y", "return (r + gamma * q_bar(x1)).clamp(0.0, 1.0)"),                       # no end at success
                ("y", "return r + gamma * (1.0 - r) * q_bar(x1)"),                             # not clipped
                ("y", "return (r + (1.0 - r) * q_bar(x1)).clamp(0.0, 1.0)"))                   # no discount
    for key, line in mistakes:
        answer = "\n".join(line if k == key else piece for k, piece in pieces.items())
        with pytest.raises(AssertionError):
            exercises.check_bootstrap_target(filled("02", "my_bootstrap_target", answer))
