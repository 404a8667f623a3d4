"""The shipped recognition models (versioned ``.npz`` files written by ``actimap train``)."""
