"""The package version, in one place (read by the build too)."""

VERSION = "0.2.0"
