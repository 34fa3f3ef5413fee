"""The application: command line, runs, plots, recordings. Only this layer prints or writes files."""
