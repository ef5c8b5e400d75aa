"""Jobs: the workflows a command runs end to end (one part's plan, a catalogue's batch), above planning and exports.

planning/ plans and exports/ writes; a job loads a part, calls both and writes its folder, so neither of
those packages imports the other's caller. The command line (vpdrake.cli) only parses, calls a job and prints.
"""
