"""`python -m pathtracer.cli`: the pathtracer command."""
from pathtracer.cli import main

main()
