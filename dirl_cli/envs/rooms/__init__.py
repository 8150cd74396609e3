"""The rooms world (paper, appendix "Case Study: Rooms Environment"): everything dirl knows
about it, and the only place that knows it. Its ``ENV_KINDS`` entry
(:mod:`dirl_cli.envs.registry`) names these modules; nothing here is imported until used.

* :mod:`.envdef`: ``RoomsEnvDef``, the env file's fields (pure data);
* :mod:`.sim`: the layout (``RoomsWorld``) and the batched simulator (``RoomsSim``);
* :mod:`.gym_env`: one world as a gymnasium ``Env``;
* :mod:`.predicates`: ``reach(row, col)`` and ``avoid(row, col)``;
* :mod:`.route`: the reach value shaped along the route through the doors, reachability;
* :mod:`.abilities`: the world abilities the kind declares (:mod:`dirl_cli.envs.abilities`)
  and the env file's checks;
* :mod:`.worldview`, :mod:`.plots`: the text map and the pictures.
"""
