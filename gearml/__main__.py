from gearml.cli import console

console()
