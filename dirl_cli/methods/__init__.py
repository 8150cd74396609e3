"""Methods: a specification -> learning problems -> a policy (DiRL, SPECTRL, TLTL)."""
