"""The control law as pure, jittable functions: TeCVP eq. 5-22 and the VMC baseline eq. 23-25
(``controllers``, start here), the reference trajectories (``planners``) and the gain pytrees (``gains``).

May import ``model`` only."""
