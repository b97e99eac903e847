"""MTS3, the Multi Time Scale State Space model (Shaj et al., NeurIPS 2023): TAWM's Appendix D baseline.

Written from the paper and the authors' code (github.com/ALRhub/MTS3): a fast worker SSM stepping every
Δt under a slow task SSM stepping once per window of H steps, trained by masked-observation Gaussian NLL.
The equations, the training recipe and the deviations from the authors' code are in docs/mts3.md.
"""

from tawm_models.mts3.config import Mts3Config
from tawm_models.mts3.data import obs_normalisation
from tawm_models.mts3.learner import Mts3Learner, gaussian_nll
from tawm_models.mts3.model import Mts3Model, Mts3Output

__all__ = ["Mts3Config", "Mts3Learner", "Mts3Model", "Mts3Output", "gaussian_nll", "obs_normalisation"]
