"""MTS3, the Multi Time Scale State Space model (Shaj et al., NeurIPS 2023): TAWM's Appendix D baseline.

Written from the paper and the authors' code (github.com/ALRhub/MTS3). The paper is not in this
project's offline references, so its equations are written out below rather than cited by number;
the paper's model section (two coupled SSMs) and inference section (conditioning and
marginalisation at each time scale) are what the parts implement. Notation: m = latent
observation width (authors 30), latent states 2·m; o observation, a action, H window length.

Factorised beliefs (``gaussian.Belief``; RKN, Becker et al. 2019, adopted by MTS3):
    Σ = [[diag σu, diag σs], [diag σs, diag σl]], observation model H_obs = [I 0].

Worker / fast SSM, steps every Δt (``Mts3Model.worker_beliefs``):
    model      p(z_{t+1} | z_t, a_t, l_k) = N(A z_t + b(a_t) + C l_k, Q)
    update     z_t⁺ from z_t⁻ and the encoded latent observation (w_t, σ_t) = enc(o_t): the
               factorised Kalman update, gain q_u = σu/(σu+σ_t), q_l = σs/(σu+σ_t)
               (``gaussian.kalman_update``, RKN eqs. 2-7); masked o_t: z_t⁺ = z_t⁻ exactly
    predict    μ⁻ = A μ⁺ + b(a_t) + C μ_l,  Σ⁻ = A Σ⁺ Aᵀ + C Σ_l Cᵀ + Q, keeping the diagonals of
               the blocks (``gaussian.linear_transform``, RKN supplement eqs. 10-12); l_k is the
               task posterior of the step's window, as in the authors' code
    decoder    p(o_{t+1} | z_{t+1}⁻) = N(d_μ(μ⁻), d_σ(σu, σl, σs))  (split decoder)

Task / slow SSM, steps once per window of H fast steps (``Mts3Model.task_beliefs``):
    model      p(l_k | l_{k-1}, α_k) = N(X l_{k-1} + Y α_k, S)
    abstract observation β_k = {(o_t, t/H)} of window k, each encoded to (w_t, σ_t) (time embedding)
    update     batched Kalman update on the whole set: Λ⁺ = Λ⁻ + Σ_t Hᵀ σ_t⁻¹ H,
               μ⁺ = μ⁻ + Σ⁺ Σ_t Hᵀ σ_t⁻¹ (w_t − H μ⁻)   (``gaussian.batch_update``); masked
               elements contribute nothing; an all-masked window keeps l_k⁺ = l_k⁻ exactly
    abstract action α_k from {(a_t, t/H)} of window k by Bayesian aggregation (Volpp et al.
               2021) under a N(0, I) prior: σ_α = (1 + Σ σ_t⁻¹)⁻¹, μ_α = σ_α Σ x_t σ_t⁻¹
               (``gaussian.bayesian_aggregation``)
    predict    μ_{k+1}⁻ = X μ_k⁺ + Y μ_α,  Σ_{k+1}⁻ = X Σ_k⁺ Xᵀ + Y Σ_α Yᵀ + S

Training (``Mts3Learner.update``): Gaussian NLL of o_{t+1} under the decoder, summed over
dimensions and averaged over steps, with 15 % of single observations (a fixed rate, as the
authors' mask) and whole windows masked, at a rate ~ U(0, r) with the authors' task_imp curriculum
r = 0.05 raised by 0.1 seven times to 0.75 (every 15 updates here, every 10 epochs there), the
first window always shown: MTS3's imputation-style self-supervision;
gradients through the worker state are cut at window boundaries as in the authors' code. Adam, lr 3e-3, gradient norm clipped at 5. Observations are normalised with the training split's
mean and std, stored in the model's buffers (and so in every state dict).
Evaluation (``Mts3Learner.predict``): a context of observations (the authors use 2·H), then the
rest of the sequence open loop: future observations are masked, so both SSMs run on priors.

Deviations from the authors' code, and why:
- The task covariance includes Y Σ_α Yᵀ as the paper's predict step has it; the authors' code
  drops it (a list concatenation in ``Predict.forward`` discards the abstract action's part).
- The batched update is computed as one Kalman update with the set's precision-weighted mean and
  summed precision: algebraically identical to the precision form above (every element shares
  H_obs), and it avoids inverting the prior covariance.
- The window-mask curriculum counts updates, not epochs (``Mts3Config.window_mask_every``), and
  masks are drawn per update from a seeded generator (theirs once per epoch). Their curriculum
  raises obs_imp as well, but their mask never reads it (0.15 is hard-coded), so neither does ours.
- The encoders' latent means have no LayerNorm by default (every MTS3 config of theirs has
  out_norm 'none'); ``encoder_out_norm=True`` adds it (their 'post', used in ACRKN/HiP-RSSM).
- Targets are next observations (the authors' ``next_state``/``observations``); their ``delta``
  targets, reward decoder and the normalisation of actions (ours already lie in [-1, 1]) are
  not implemented. The time embedding is t/H also in a short last window (they use t/length).
Option beyond the authors' code: ``transition_identity=True`` and ``bandwidth >= 0`` give A and X
RKN's banded blocks with + I on the diagonal ones (the state persists by default). The authors'
MTS3 config asks for ``bandwidth: 3`` (``addIdentity: True`` is in their ACRKN/HiP-RSSM configs,
not MTS3's) but the version of their code read applies no band, so the defaults here are full
blocks without identity, as their runs learned them; the initialisation W11 = W22 = 0, W12 = 0.2 I, W21 = -0.2 I (also for C, Y) is theirs.
Known property kept from the authors: with every observation shown, the worker's task belief for
window k has seen all of window k, so one-step (teacher-forced) NLL is optimistic; open-loop
metrics after the context are free of this, and are what the authors report. Likewise the
task prior of window k uses all of window k's actions (α_k), so a prediction inside a window
depends on that window's later actions too: fine open loop, where the whole action sequence is
given.

Integration (issue 7, phase 2): ``python -m tawm_models.train --model mts3 --dt.fixed 2.5ms
--mts3.window H`` trains it (``Mts3Learner.from_train_config``; ``fit_to_data`` takes the
normalisation from the trainer's training split and refuses, in one line, a store without
sequences of H·W steps at that Δt: ``tawm_models.mts3.data``); ``evaluate.prediction_error``
scores it after a 2·H context (``evaluate.prediction_error.decoding``); ``tawm_models.mts3.planning``
lets MPPI plan with it beside a TD-MPC2 model's reward and value (Appendix D of the TAWM paper).
"""

from tawm_models.mts3.config import Mts3Config
from tawm_models.mts3.data import obs_normalisation
from tawm_models.mts3.learner import Mts3Learner, gaussian_nll
from tawm_models.mts3.model import Mts3Model, Mts3Output

__all__ = ["Mts3Config", "Mts3Learner", "Mts3Model", "Mts3Output", "gaussian_nll", "obs_normalisation"]
