"""The KL divergence that the adaptive learning rate reads.

torchrl's `ClipPPOLoss` reports ``kl_approx``, the minibatch mean of
log pi_old(a) - log pi(a) at the collected actions. With the tanh-squashed
Gaussian that estimate breaks where the policy saturates: an action whose
pre-tanh value lies beyond ~9 is stored as tanh(u) = +-0.99999994 in float32,
the recomputed log-probability inverts the rounded action instead of u. At
equal parameters the stored and recomputed values still agree (checked on
run 33a's policy), but once the parameters move such a sample's ratio is
taken at the wrong point: 33a's estimate read 0.4-137 nats where the closed
form read 0.004-0.04. A handful of such samples keep the estimate above
twice the target, and rl-games' rule then divides the rate down to its
floor (run 17c, docs/learning.md).

rl-games (the thesis's trainer) computes the KL in closed form from the
Gaussians' means and scales instead; tanh is a bijection, so the KL of the
pre-tanh Gaussians is exactly that of the squashed ones, and it needs no
actions at all.
"""

import torch


def gaussian_kl(loc_old, scale_old, loc_new, scale_new):
  """Mean over the batch of KL(N(loc_old, scale_old) || N(loc_new, scale_new))
  [nats], summed over the action dimensions: diagonal Gaussians, (..., 4), in
  the actor's pre-tanh action units (the "loc" and "scale" it writes)."""
  variance_ratio = (scale_old / scale_new) ** 2
  per_dimension = 0.5 * (variance_ratio + ((loc_new - loc_old) / scale_new) ** 2
                         - 1.0 - torch.log(variance_ratio))
  return per_dimension.sum(-1).mean()


class LastGaussian:
  """The (loc, scale) a Gaussian head module last returned, detached:
  (..., 4) each, in the actor's pre-tanh action units, as `gaussian_kl` reads;
  ``loc_in_graph`` the same loc with its gradient, for `bounds_loss`.

  A forward hook on the head: after the loss's forward pass it holds the
  current policy's Gaussian for exactly that minibatch, so the closed-form KL
  needs no second pass of the actor (which took ~11 % of a training run's
  wall time; py-spy, run 21b). `remove` takes the hook off.
  """

  def __init__(self, head):
    self.loc = self.scale = self.loc_in_graph = None
    self._handle = head.register_forward_hook(self._keep)

  def _keep(self, module, inputs, output):
    loc, scale = output
    self.loc, self.scale = loc.detach(), scale.detach()
    self.loc_in_graph = loc  # for a loss on the mean (`bounds_loss`)

  def remove(self):
    self._handle.remove()
