"""The system file: one YAML document describing a whole esb system (its robots, each service's settings, the
network and the hosts), as typed pydantic models (esb_config.models) read by one loader (esb_config.load)."""
