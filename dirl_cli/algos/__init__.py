"""Edge learners. Each learner is one readable file exposing ``learn(task, cfg, rng, callback)``."""
