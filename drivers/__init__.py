"""Device codecs (bytes -> samples), transports (pyserial / python-can) and fake devices."""
