"""The config sections as typed dataclasses: what `marstrav.schema` composes conf/ onto.

One module per stage's section, each the class the library takes (labels.tc takes
`configs.labels.TCConfig`, and so on). They live together, apart from the code that
uses them, because every stage checks the whole schema at start: a stage's DVC deps
then include this small package, not the simulator's or the trainer's code. Only
numpy is imported: Hydra's plugin scan imports the schema in every composing process.
"""
