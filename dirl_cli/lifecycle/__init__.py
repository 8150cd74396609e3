"""A run's life over the methods: ``train`` (a new or resumed run directory: lock,
interrupt, the method's training, the final judged rollouts), ``evaluate`` (a finished run
loaded, checked and judged on fresh rollouts) and ``judged_at_training`` (``dirl eval``
reusing the rollouts judged at the end of training).

May import: the library below it (not cli, sweep, export, views).
"""
