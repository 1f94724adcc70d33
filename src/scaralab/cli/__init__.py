"""Command-line interface (typer): parse, load, call one library function, save, print."""
