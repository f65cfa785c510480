"""``rpfd profile``: validate profiles, or document every key."""

from __future__ import annotations

import argparse

import yaml

from rpfd.profile import load_profile, profile_doc


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("profiles", nargs="*", help="profile YAML files to validate")
    p.add_argument("--doc", action="store_true", help="print every key with its default and meaning")
    p.add_argument("--dump", action="store_true", help="print the validated profile with defaults filled in")


def run(args: argparse.Namespace) -> int:
    if args.doc:
        print(profile_doc())
    for path in args.profiles:
        prof = load_profile(path)
        if args.dump:
            print(yaml.safe_dump(prof.model_dump(mode="json"), sort_keys=False))
        else:
            print(f"{path}: ok")
    return 0
