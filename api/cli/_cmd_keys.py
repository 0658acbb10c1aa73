"""``impactlab keys``: create, list and revoke API keys (stored hashed)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from api.core import NotFound, Settings
from api.store import TrialStore, create_key, list_keys, revoke_key

from ._errors import fail
from ._format import dumps

HELP = "Create, list or revoke API keys (the key is printed once, stored hashed)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    data_dir_help = "Trial store directory (default IMPACTLAB_DATA_DIR or ./impactlab-data)."
    parser.add_argument("--data-dir", type=Path, default=None, help=data_dir_help)
    # accepted after the action too (``keys create --data-dir D``); SUPPRESS
    # keeps an earlier ``keys --data-dir D create`` from being overwritten
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--data-dir", type=Path, default=argparse.SUPPRESS, help=data_dir_help)
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="print JSON (for scripts)")
    parser.add_argument("--json", action="store_true", help="print JSON (for scripts)")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    create = actions.add_parser("create", parents=[common], help="Make a new key and print it once.")
    create.add_argument("--scope", choices=["read", "write"], required=True)
    create.add_argument("--label", default=None, help="A note saying whose key it is.")
    actions.add_parser("list", parents=[common], help="List key ids and scopes (never the keys).")
    revoke = actions.add_parser("revoke", parents=[common], help="Delete a key by its id.")
    revoke.add_argument("key_id")


def run(args: argparse.Namespace) -> int:

    data_dir = args.data_dir if args.data_dir is not None else Settings.from_env().data_dir
    store = TrialStore(data_dir)
    if args.action == "create":
        key_id, token = create_key(store, args.scope, args.label)
        if args.json:
            print(dumps({"key": token, "key_id": key_id, "scope": args.scope,
                         "label": args.label}))
        else:
            print(token)
        print(f"key id {key_id}, scope {args.scope}: store the key now, it is not shown again",
              file=sys.stderr)
        return 0
    if args.action == "list":
        keys = list_keys(store)
        if args.json:
            print(dumps({"keys": keys}))
        for key in [] if args.json else keys:
            print(f"{key['key_id']}\t{key['scope']}\t{key['created']}\t{key['label'] or ''}")
        return 0
    try:
        revoke_key(store, args.key_id)
    except NotFound as error:
        return fail("keys revoke", str(error), 1)
    if args.json:
        print(dumps({"revoked": args.key_id}))
    return 0
