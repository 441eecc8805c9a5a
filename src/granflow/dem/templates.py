"""One object per engine stage, and the run sequence every stage shares (ASE's CalculatorTemplate).

A :class:`DeckTemplate` knows its deck (per engine family), the deck variables a set-up gives it, the
extra files it needs, and how to read its results; :meth:`DeckTemplate.execute` is the one run
sequence: variables (with the engine seeds), check against the deck, params.json, the glued base
layer, the resolved deck and its shared includes, the engine run, the results. A set-up (plane
prepare, plane probe, heap) is a subclass with those four answers; a second engine is a second deck
family (see :data:`granflow.dem.engine.ENGINES`), not a second copy of this sequence.
"""

from __future__ import annotations

import json
import pathlib

from granflow.dem.deck import base_commands, check_variables, deck_includes, random_monolayer, resolve_deck
from granflow.dem.engine import DECK_NAME, EngineProfile, run_deck
from granflow.dem.files import read_result, write_json
from granflow.dem.material import prime_seed

#: LIGGGHTS wants seeds that are primes above 10000: the fixed ones of the particle templates.
SEED_TEMPLATE, SEED_DISTRIBUTION = 15485863, 32452843


def engine_seeds(seed, streams=("seed",)):
    """Deck seeds for a set-up's seed: one prime per random stream, and the fixed template seeds.

    The first stream is the insertion (7919 * seed), further ones use other multipliers (104729, ...).
    """
    multipliers = (7919, 104729, 1299709, 15485857)
    out = {name: prime_seed(m * seed) for name, m in zip(streams, multipliers)}
    return out | {"seed_template": SEED_TEMPLATE, "seed_distribution": SEED_DISTRIBUTION}


class DeckTemplate:
    """One stage of a DEM set-up on one engine: write input, execute, read results.

    Subclasses set `stage`, `deck` (the template's file name; `decks` maps an engine family to another
    name where it differs), `title`, `base_layer`, `end_marker`, and implement :meth:`variables` and, where there is
    something to read, :meth:`read_results`.
    """

    stage = ""
    deck = ""
    decks: dict = {}
    title = "granflow"
    base_layer = False  # write base.in: the glued random monolayer of the set-up's footprint
    #: What the deck's last command prints: a run whose log lacks it did not reach the deck's end.
    end_marker = ""

    def deck_for(self, engine):
        """The template file of this stage for an engine family."""
        return self.decks.get(engine, self.deck)

    def variables(self, setup, **context):
        """Deck variables (numbers, or names from the deck's fixed choices)."""
        raise NotImplementedError

    def files(self, setup, **context):
        """Extra files the deck reads (name -> text), besides the shipped includes; `context` carries
        `engine`, the profile's engine family, for files written in the engine's own commands."""
        if not self.base_layer:
            return {}
        centres = random_monolayer(setup.length, setup.width, setup.base_coverage, setup.seed)
        return {"base.in": base_commands(centres, setup.diameter)}

    def params(self, setup, **context):
        """Extra entries for params.json."""
        return {}

    def read_results(self, setup, run_dir, run, **context):
        """What the stage measured; by default the checked engine run itself."""
        return run

    def check(self, setup, profile=None, **context):
        """Raise ConfigError if the deck cannot run this set-up (nothing is run or written)."""
        profile = profile or EngineProfile()
        check_variables(self.deck_for(profile.engine), self.variables(setup, **context), profile.engine)

    def execute(self, setup, run_dir, profile=None, **context):
        """The run sequence, the same for every stage and engine; returns :meth:`read_results`."""
        profile = profile or EngineProfile()
        run_dir = pathlib.Path(run_dir)
        name = self.deck_for(profile.engine)
        variables = self.variables(setup, **context)
        deck = resolve_deck(name, variables, self.title, profile.engine)  # refuses a bad set-up first
        files = self.files(setup, engine=profile.engine, **context)
        write_json(run_dir / "params.json", self.planned_params(setup, profile, variables=variables, **context))
        run = run_deck(profile, run_dir, deck, files=deck_includes(name, profile.engine) | files,
                       end_marker=self.end_marker)
        return self.read_results(setup, run_dir, run, **context)

    def planned_params(self, setup, profile=None, variables=None, **context):
        """What :meth:`execute` records in params.json for this stage (nothing is run or written): the
        stage, the set-up, the deck variables, the engine's command line, and :meth:`params`' extras.
        Two runs of a stage with equal planned params run the same deck the same way."""
        profile = profile or EngineProfile()
        variables = self.variables(setup, **context) if variables is None else variables
        return {
            "stage": self.stage, "setup": setup.to_dict(), "deck": variables,
            "engine": {"engine": profile.engine, "argv": profile.argv(), "ranks": profile.ranks},
        } | self.params(setup, **context)

    def finished(self, setup, run_dir, profile=None, required=(), **context):
        """The result this stage recorded in `run_dir` (its result.json, with the `required` keys) if it
        finished there with the same inputs, else None (nothing is run or written).

        The same inputs: params.json reads back as :meth:`planned_params` now, and the deck, its shipped
        includes and the set-up's files (base.in) on disk are the text :meth:`execute` would write now.
        result.json is written, atomically, only after a stage's results were read, so a stage killed
        mid-run has none. What is not compared: the engine build behind the same command line.
        """
        profile = profile or EngineProfile()
        run_dir = pathlib.Path(run_dir)
        recorded = read_result(run_dir / "result.json", required)
        if recorded is None:
            return None
        try:
            params = json.loads((run_dir / "params.json").read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        variables = self.variables(setup, **context)
        planned = self.planned_params(setup, profile, variables=variables, **context)
        if params != json.loads(json.dumps(planned, sort_keys=True)):
            return None
        name = self.deck_for(profile.engine)
        texts = {DECK_NAME: resolve_deck(name, variables, self.title, profile.engine)}
        texts |= deck_includes(name, profile.engine) | self.files(setup, engine=profile.engine, **context)
        for file_name, text in texts.items():
            try:
                if (run_dir / file_name).read_text() != text:
                    return None
            except (OSError, UnicodeDecodeError):
                return None
        return recorded
