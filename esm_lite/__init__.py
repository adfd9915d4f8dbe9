"""ESM-lite: a small teaching implementation of Exploring Successor Matching (ESM).

Modules
-------
utils     seeding and the one quick switch (``ESM_QUICK``)
tabular   gridworlds, successor representations and features (notebook 01)
exploration the tabular exploration experiment: HER Q-learning with each selector (notebook 01)
matching  successor matching on arrays: F, the diverse set U, Eq. (6) (notebooks 01, 03)
tasks     the goal tasks by short name, with the sparse 0/1 reward
buffer    episode replay buffer with HER relabelling
normalizer running mean/std normalisation
config    TrainConfig: every setting of a run
agent     DDPG with the UVFA critic and the successor critic (Eq. (2), (3), (5))
successor the successor Q-net up close: exercise references, inspection helpers (notebook 02)
goals     behaviour-goal selectors: her, achieved, omega, esm (Alg. 2, 3)
train     the training loop (Alg. 1)
runs      run folders on disk and their provenance
sweep     many runs from one command, locally or on Ray, and their report
methods   the one registry of methods: label, colour, line style
figures   one function per figure, drawn from data/
exercises the notebooks' exercise checks
editions  the student and executed editions of the notebooks
cli       python -m esm_lite train | sweep | report | figure | notebooks
"""

__version__ = "0.1.0"
