"""Worked examples shipped with dirl (importable after a wheel install, never imported by dirl
itself unless an env file names them)."""
