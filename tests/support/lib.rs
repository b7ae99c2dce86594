//! Support for the end-to-end tests in `tests/`: nothing yet beyond the package itself.
