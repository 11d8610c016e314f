"""The preview's web page: its data (view, state), downloads (export), server and feeder."""
