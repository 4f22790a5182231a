"""The threats pickeval withstands, one module each: listed in README.md beside this file."""
