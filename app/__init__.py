"""The app layer: run loop, callbacks, writers, command line, reports."""
