"""The control law as pure, jittable functions: TeCVP eq. 5-22 and the VMC baseline eq. 23-25
(``controllers``, start here), the reference trajectories (``planners``) and the poses they take from the
robot's own leg where its file leaves them out (``postures``), the gain pytrees, the paper's
tables and the one declaration of the gains' shapes (``gains``), and the analytic Routh and delay margins
of the stance height loop (``stability``).

May import ``model`` only."""
