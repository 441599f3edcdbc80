"""Learning the sIGP priors (SIGP.md section 7): plain ``nn.Module`` s, no Lightning.

One module per role; this one gathers them for ``from sigp_torch.learn import ...``:

* ``proposer.py``: ``LearnedProposer`` and the heuristic fan it starts from;
* ``likelihood.py``: the star joint mixture of an ego and a crowd, its exact
  log-likelihood of the true futures, the crowd's posterior over bases;
* ``losses.py``: ``JointNLL`` (the training objective) and its selection-aware
  terms (anchor regression, posterior-expected displacement).
"""
from .likelihood import (JointTerms, bases_log_density, crowd_marginal_log_density, crowd_posterior,  # noqa: F401
                         gaussian_log_density, intent_ranking, joint_log_likelihood, joint_terms)
from .losses import (JointNLL, anchor_displacement, anchor_regression, expected_displacement,  # noqa: F401
                     split_ego)
from .proposer import FAN_LATERALS, FAN_SPEEDS, SPEED_FLOOR, LearnedProposer, fan_intents  # noqa: F401
