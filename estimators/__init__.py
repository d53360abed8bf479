"""Signal processing and estimation on sensor samples (never imports tire_env)."""
