"""The local review page of `clothcli review --web`: a token-guarded server, its routes, its assets.

A grid of many iterations per page, keyboard first; every verdict is the same committed catalog write as
the terminal review. Pictures come from `clothcli.viz` (the one renderer), drawn by worker processes and
cached under the dataset root.
"""
