"""The exercise cells of notebooks 01 and 02 that hand the learner a scaffold (the loop of Alg. 2's
line 6, M(s_i, a_i, g_j) and the indicator for Eq. (6) with the first-reach value, the normalised
inputs of Eq. (3)'s target) and ask for the idea: with their solution lines replaced by a typical wrong answer, the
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
                                 ("02", "my_bootstrap_target", 4)):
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
    # the learner writes a', the state phi-bar reads, Q-bar and the clipped target y; the cell gives the inputs
    def answer(actor="agent.actor_target", critic="agent.critic_target", x1='states["next_obs" if phi_state == "current" else "next2_obs"]',
               y="(r + gamma * (1.0 - r) * q_bar).clamp(0.0, 1.0)"):
        return "\n".join([f"a1 = {actor}(s1, g)", f"x1 = {x1}",
                          f"q_bar = ({critic}.psi(s1, a1) * {critic}.phi(x1, g)).sum(dim=-1)", f"return {y}"])
    exercises.check_bootstrap_target(filled("02", "my_bootstrap_target", answer()))
    mistakes = (answer(x1='states["next2_obs" if phi_state == "current" else "next_obs"]'),   # the readings swapped
                answer(x1='states["next_obs"]'),                                             # s' under both readings
                answer(x1='states["next2_obs"]'),                                            # s'' under both readings
                answer(actor="agent.actor"),                                                 # the online actor
                answer(critic="agent.critic"),                                               # the online critic
                answer(y="r + gamma * (1.0 - r) * q_bar"),                                   # no clip
                answer(y="(r + gamma * q_bar).clamp(0.0, 1.0)"))                             # no end at success
    for wrong in mistakes:
        with pytest.raises(AssertionError):
            exercises.check_bootstrap_target(filled("02", "my_bootstrap_target", wrong))


# ----- the shape of notebooks 01 and 02: one lab of two parts -------------------------------------

import re


def cells(notebook: str):
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    return nbformat.read(path, as_version=4).cells


def required(notebook: str):
    """The cells before the notebook's "## Optional, not part of the lab"."""
    all_cells = cells(notebook)
    end = next(i for i, c in enumerate(all_cells) if c.cell_type == "markdown" and c.source.startswith("## Optional"))
    return all_cells[:end]


@pytest.mark.parametrize("notebook", ["01", "02", "03", "04"])
def test_section_estimates_add_up_to_the_stated_total_and_fit_the_lab(notebook):
    part = required(notebook)
    stated = int(re.search(r"\(about (\d+) minutes", part[0].source).group(1))
    estimates = [int(m.group(1)) for c in part if c.cell_type == "markdown"
                 for m in re.finditer(r"\*Estimated time: (\d+) min", c.source)]
    assert sum(estimates) == stated, f"{notebook}: the sections' estimates {estimates} add up to {sum(estimates)}, not {stated}"
    assert 35 <= stated <= 50, f"{notebook}: the required part should take 35-50 minutes, not {stated}"
    headings = [c for c in part if c.cell_type == "markdown" and c.source.startswith("## ")]
    assert all("*Estimated time:" in c.source for c in headings), "every required section states its time"


@pytest.mark.parametrize("notebook", ["01", "02", "03", "04"])
def test_markdown_cells_are_short_and_required_exercises_have_checks(notebook):
    for i, c in enumerate(cells(notebook)):
        if c.cell_type == "markdown":
            assert len(c.source.split()) <= 200, f"{notebook}[{i}] has {len(c.source.split())} words"
    part = required(notebook)
    exercises_ = [i for i, c in enumerate(part) if "exercise" in editions.tags(c)]
    checks = [i for i, c in enumerate(part) if "check" in editions.tags(c)]
    assert len(exercises_) >= 2 and len(checks) >= len(exercises_)
    assert all(any(j > i for j in checks) for i in exercises_)


def test_01_gives_no_exercise_away_before_its_check():
    part = required("01")
    check1 = next(i for i, c in enumerate(part) if "check_td_sr_update" in c.source)
    check2 = next(i for i, c in enumerate(part) if "check_select_diverse" in c.source)
    assert not any("by the sample" in c.source for c in part[:check1]), "Exercise 1's sampled target is given away"
    assert not any("farthest" in c.source for c in part[:check2]), "Exercise 2's farthest-point rule is given away"
    check3 = next(i for i, c in enumerate(part) if "check_first_reach_scores" in c.source)
    assert not any("M(g,g)\\, Q" in c.source for c in part[:check3]), "Exercise 3's first-passage identity is given away"
    assert not any("matching`" in c.source or "matching." in c.source for c in part[:check2] if c.cell_type == "markdown"), \
        "the module that solves Exercise 2 is named before its check"
    every = cells("01")
    td = next(i for i, c in enumerate(every) if "td_successor_representation" in c.source)
    assert "ever more slowly" in every[td + 1].source, "the TD error printed in Sec. 3 needs its reading"


def test_02_asks_for_the_prediction_before_the_printout_that_answers_it():
    part = required("02")
    predict = next(i for i, c in enumerate(part) if "my_prediction = {" in c.source)
    printout = next(i for i, c in enumerate(part) if "compare_prediction(my_prediction" in c.source)
    assert predict < printout
    assert not any("Answers to" in c.source for c in part)
    assert not any("why (b)" in c.source.lower() for c in part), "a heading or table names Exercise 3's answer"
    check3 = next(i for i, c in enumerate(part) if "check_next_target_choice" in c.source)
    assert not any("off-policy" in c.source for c in part[:check3] if c.cell_type == "markdown"), \
        "Exercise 3's answer is stated before its check"
    assert not any(exercises.NEXT_TARGET_WHY[:40] in c.source for c in part), "the check's explanation is in a cell"
    assert sum("met at reset" in c.source for c in part) == 1, "the at-reset artefact is stated once"


def test_01_exercise_3_leaves_the_discount_step_to_the_learner():
    part = required("01")
    check3 = next(i for i, c in enumerate(part) if "check_first_reach_scores" in c.source)
    before = "\n".join(c.source for c in part[:check3])
    assert "a diagonal entry of M" not in before, "the hint that nearly dictates Exercise 3's formula is back"
    assert "\\gamma Q" not in before and "gamma * M[candidates" not in before.split("BEGIN SOLUTION")[0]


def test_02_exercise_2_asks_for_the_state_and_the_bias_follows_exercise_3():
    part = required("02")
    ex2 = next(i for i, c in enumerate(part) if "def my_bootstrap_target(" in c.source)
    assert "(the box of Sec. 1)" not in part[ex2 - 1].source
    assert "t + 2" not in part[ex2].source, "the docstring tells which state next2_obs is"
    check3 = next(i for i, c in enumerate(part) if "check_next_target_choice" in c.source)
    assert part[check3 + 1].source.startswith("## 4. Results"), "the reason for (b) is the check's message, no section"
    assert not any("run still in training" in c.source for c in part)
