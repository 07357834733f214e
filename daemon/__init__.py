"""The shell around the fusion core: configuration, service loop, zenoh, recording, command line."""
