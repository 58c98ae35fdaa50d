"""Closed vocabularies and household facts (ProcTHOR databases, FlowMaps paper ids).

Everything here is data transcribed from `docs/reference/procthor.md`; sizes are metres,
width (x) x depth (y) x height (z) in the piece's own frame (depth is front-to-back).
"""

from __future__ import annotations

OBJECT_CLASSES: tuple[str, ...] = (
    "Apple", "Egg", "Fork", "Kettle", "Ladle", "Lettuce", "Pencil", "Potato", "SaltShaker",
    "SoapBottle", "SprayBottle", "Tomato", "WineBottle", "Book", "Bottle", "Knife", "Spatula",
    "Bread", "ButterKnife", "Candle", "CellPhone", "Newspaper", "Vase", "AlarmClock", "KeyChain",
    "Laptop", "Pen", "RemoteControl", "Spoon", "Watch", "BaseballBat", "BasketBall", "DishSponge",
    "ToiletPaper", "TissueBox", "TeddyBear", "SoapBar", "PaperTowelRoll", "DeskLamp",
    "TennisRacket", "Cloth",
)
RECEPTACLE_CLASSES: tuple[str, ...] = (
    "CounterTop", "Plate", "Pot", "ShelvingUnit", "Chair", "DiningTable", "Dresser", "ArmChair",
    "Bed", "Sink", "Sofa", "TVStand", "GarbageCan", "SideTable", "Desk", "CoffeeTable", "Box",
)
ROOM_TYPES: tuple[str, ...] = ("Kitchen", "LivingRoom", "Bedroom", "Bathroom")

OBJECT_ID: dict[str, int] = {name: i for i, name in enumerate(OBJECT_CLASSES)}
RECEPTACLE_ID: dict[str, int] = {name: i for i, name in enumerate(RECEPTACLE_CLASSES)}

# Receptacles that stand on other furniture rather than on the floor.
SMALL_RECEPTACLES: tuple[str, ...] = ("Plate", "Pot", "Box")

COMPATIBILITY: dict[str, dict[str, float]] = {
    "Apple": {"DiningTable": 0.24, "CounterTop": 0.16, "Desk": 0.16, "SideTable": 0.08, "CoffeeTable": 0.08, "Sink": 0.04, "Sofa": 0.04, "Bed": 0.04, "ShelvingUnit": 0.03, "TVStand": 0.03, "Plate": 0.02, "Chair": 0.02, "ArmChair": 0.01},
    "Egg": {"Sink": 0.09, "CounterTop": 0.06},
    "Fork": {"CounterTop": 0.18, "DiningTable": 0.12, "Plate": 0.08, "Sink": 0.07, "Desk": 0.01, "SideTable": 0.01},
    "Kettle": {"CounterTop": 0.1, "DiningTable": 0.01},
    "Ladle": {"CounterTop": 0.09, "DiningTable": 0.01},
    "Lettuce": {"Sink": 0.11, "CounterTop": 0.1, "DiningTable": 0.05},
    "Pencil": {"Desk": 0.34, "Dresser": 0.09, "DiningTable": 0.08, "SideTable": 0.04, "CoffeeTable": 0.03, "TVStand": 0.03, "Box": 0.02, "Sofa": 0.01, "CounterTop": 0.01, "Chair": 0.004},
    "Potato": {"CounterTop": 0.18, "DiningTable": 0.1, "Sink": 0.03},
    "SaltShaker": {"CounterTop": 0.27, "CoffeeTable": 0.04, "DiningTable": 0.04, "SideTable": 0.01},
    "SoapBottle": {"CounterTop": 0.5, "Sink": 0.03, "SideTable": 0.01},
    "SprayBottle": {"Dresser": 0.11, "CounterTop": 0.09, "CoffeeTable": 0.07, "ShelvingUnit": 0.05, "Desk": 0.05, "DiningTable": 0.05, "SideTable": 0.05},
    "Tomato": {"CounterTop": 0.13, "DiningTable": 0.07, "Sink": 0.07, "Plate": 0.01},
    "WineBottle": {"CounterTop": 0.05, "DiningTable": 0.04},
    "Book": {"Desk": 0.47, "Dresser": 0.25, "CoffeeTable": 0.24, "Bed": 0.18, "DiningTable": 0.18, "ArmChair": 0.09, "Sofa": 0.08, "SideTable": 0.08, "ShelvingUnit": 0.05, "Chair": 0.03, "TVStand": 0.03, "CounterTop": 0.02},
    "Bottle": {"TVStand": 0.18, "DiningTable": 0.17, "Desk": 0.16, "SideTable": 0.11, "CoffeeTable": 0.09, "CounterTop": 0.03, "Dresser": 0.01, "ArmChair": 0.01, "Chair": 0.004},
    "Knife": {"CounterTop": 0.18, "Sink": 0.05, "DiningTable": 0.04},
    "Spatula": {"CounterTop": 0.27, "Pot": 0.01, "Sink": 0.01},
    "Bread": {"CounterTop": 0.21, "DiningTable": 0.11},
    "ButterKnife": {"CounterTop": 0.25, "DiningTable": 0.1, "Sink": 0.01, "SideTable": 0.01},
    "Candle": {"CounterTop": 0.12, "TVStand": 0.11, "Dresser": 0.08, "DiningTable": 0.06, "CoffeeTable": 0.05, "SideTable": 0.04, "GarbageCan": 0.01},
    "CellPhone": {"Desk": 0.24, "Dresser": 0.13, "CoffeeTable": 0.1, "Bed": 0.06, "SideTable": 0.05, "DiningTable": 0.05, "ArmChair": 0.03, "TVStand": 0.03, "CounterTop": 0.02, "Sofa": 0.01, "Chair": 0.004},
    "Newspaper": {"Sofa": 0.11, "DiningTable": 0.06, "Dresser": 0.04, "CoffeeTable": 0.03, "ShelvingUnit": 0.03, "TVStand": 0.03, "Desk": 0.03, "SideTable": 0.02, "ArmChair": 0.01, "Chair": 0.01},
    "Vase": {"CoffeeTable": 0.17, "DiningTable": 0.15, "Dresser": 0.15, "ShelvingUnit": 0.13, "TVStand": 0.11, "SideTable": 0.09, "Desk": 0.08, "CounterTop": 0.03, "Plate": 0.01},
    "AlarmClock": {"SideTable": 0.23, "Dresser": 0.12, "TVStand": 0.11, "Desk": 0.08, "CoffeeTable": 0.06, "ShelvingUnit": 0.05, "Sofa": 0.01, "Bed": 0.01, "DiningTable": 0.01, "ArmChair": 0.01, "Chair": 0.004},
    "KeyChain": {"Desk": 0.22, "CoffeeTable": 0.09, "TVStand": 0.08, "SideTable": 0.07, "Dresser": 0.04, "ArmChair": 0.03, "DiningTable": 0.02},
    "Laptop": {"Desk": 0.43, "DiningTable": 0.24, "Bed": 0.22, "Sofa": 0.2, "CoffeeTable": 0.19, "Dresser": 0.11, "ArmChair": 0.08, "TVStand": 0.05, "SideTable": 0.02, "Chair": 0.01},
    "Pen": {"Desk": 0.32, "Dresser": 0.09, "DiningTable": 0.05, "CoffeeTable": 0.04, "SideTable": 0.04, "CounterTop": 0.01, "Chair": 0.004},
    "RemoteControl": {"CoffeeTable": 0.22, "TVStand": 0.18, "Sofa": 0.17, "Dresser": 0.11, "Desk": 0.09, "ArmChair": 0.08, "DiningTable": 0.08, "SideTable": 0.06, "Bed": 0.04, "Chair": 0.01},
    "Spoon": {"CounterTop": 0.18, "Sink": 0.07, "DiningTable": 0.02},
    "Watch": {"TVStand": 0.08, "CoffeeTable": 0.06, "Desk": 0.04, "SideTable": 0.02, "Dresser": 0.01, "DiningTable": 0.01, "Chair": 0.004},
    "BaseballBat": {"TVStand": 0.05, "Desk": 0.04, "CoffeeTable": 0.03, "Bed": 0.02, "Sofa": 0.01, "DiningTable": 0.01, "SideTable": 0.004},
    "BasketBall": {"ShelvingUnit": 0.05, "CoffeeTable": 0.04, "ArmChair": 0.04, "Dresser": 0.03, "Bed": 0.02, "SideTable": 0.02, "Box": 0.02, "Sofa": 0.01, "DiningTable": 0.01, "Chair": 0.01},
    "DishSponge": {"Sink": 0.19, "CounterTop": 0.16, "SideTable": 0.01},
    "ToiletPaper": {"CounterTop": 0.13, "GarbageCan": 0.04},
    "TissueBox": {"CounterTop": 0.04, "CoffeeTable": 0.03, "TVStand": 0.03, "Desk": 0.03, "SideTable": 0.02, "Dresser": 0.01},
    "TeddyBear": {"Bed": 0.12, "Desk": 0.01, "SideTable": 0.01, "ArmChair": 0.01},
    "SoapBar": {"CounterTop": 0.16, "Dresser": 0.01},
    "PaperTowelRoll": {"CounterTop": 0.11, "SideTable": 0.004},
    "DeskLamp": {"Desk": 0.29, "SideTable": 0.21, "Dresser": 0.15, "DiningTable": 0.13, "CoffeeTable": 0.11, "TVStand": 0.08, "ShelvingUnit": 0.05},
    "TennisRacket": {"CoffeeTable": 0.02, "Bed": 0.01, "DiningTable": 0.01, "SideTable": 0.01},
    "Cloth": {"CounterTop": 0.1, "SideTable": 0.01},
}

SMALL_RECEPTACLE_SUPPORT: dict[str, dict[str, float]] = {
    "Plate": {"DiningTable": 0.39, "CounterTop": 0.15, "CoffeeTable": 0.11, "Desk": 0.08, "Sink": 0.04, "SideTable": 0.03, "TVStand": 0.03, "Dresser": 0.01, "Chair": 0.007},
    "Pot": {"CounterTop": 0.13, "DiningTable": 0.1, "CoffeeTable": 0.08, "Desk": 0.07, "ShelvingUnit": 0.05, "SideTable": 0.04, "TVStand": 0.03, "Sink": 0.01, "Dresser": 0.01},
    "Box": {"CoffeeTable": 0.17, "TVStand": 0.11, "ShelvingUnit": 0.08, "DiningTable": 0.06, "SideTable": 0.06, "ArmChair": 0.01, "Desk": 0.01, "Bed": 0.01, "Chair": 0.004},
}

OBJECT_SIZES: dict[str, tuple[float, float, float]] = {
    "Apple": (0.1, 0.1, 0.12),
    "Egg": (0.05, 0.05, 0.08),
    "Fork": (0.03, 0.23, 0.03),
    "Kettle": (0.2, 0.21, 0.19),
    "Ladle": (0.08, 0.29, 0.05),
    "Lettuce": (0.15, 0.24, 0.15),
    "Pencil": (0.01, 0.18, 0.01),
    "Potato": (0.08, 0.12, 0.08),
    "SaltShaker": (0.07, 0.07, 0.11),
    "SoapBottle": (0.12, 0.1, 0.24),
    "SprayBottle": (0.03, 0.11, 0.25),
    "Tomato": (0.12, 0.13, 0.1),
    "WineBottle": (0.09, 0.09, 0.33),
    "Book": (0.22, 0.27, 0.03),
    "Bottle": (0.11, 0.11, 0.25),
    "Knife": (0.01, 0.33, 0.05),
    "Spatula": (0.06, 0.3, 0.02),
    "Bread": (0.16, 0.29, 0.14),
    "ButterKnife": (0.01, 0.26, 0.03),
    "Candle": (0.05, 0.05, 0.17),
    "CellPhone": (0.08, 0.15, 0.01),
    "Newspaper": (0.33, 0.13, 0.03),
    "Vase": (0.18, 0.17, 0.21),
    "AlarmClock": (0.19, 0.09, 0.18),
    "KeyChain": (0.13, 0.07, 0.01),
    "Laptop": (0.4, 0.3, 0.29),
    "Pen": (0.01, 0.2, 0.01),
    "RemoteControl": (0.06, 0.21, 0.02),
    "Spoon": (0.04, 0.21, 0.02),
    "Watch": (0.08, 0.05, 0.04),
    "BaseballBat": (0.08, 0.09, 0.96),
    "BasketBall": (0.24, 0.24, 0.24),
    "DishSponge": (0.07, 0.14, 0.03),
    "ToiletPaper": (0.07, 0.07, 0.12),
    "TissueBox": (0.2, 0.1, 0.15),
    "TeddyBear": (0.47, 0.33, 0.47),
    "SoapBar": (0.05, 0.09, 0.02),
    "PaperTowelRoll": (0.08, 0.06, 0.21),
    "DeskLamp": (0.26, 0.29, 0.46),
    "TennisRacket": (0.26, 0.65, 0.04),
    "Cloth": (0.21, 0.18, 0.02),
}

RECEPTACLE_SIZES: dict[str, tuple[float, float, float]] = {
    "CounterTop": (2.44, 0.61, 0.94),  # one straight module; L/C/island shapes are built from modules
    "Plate": (0.24, 0.24, 0.02),
    "Pot": (0.29, 0.31, 0.16),
    "ShelvingUnit": (0.91, 0.34, 1.44),
    "Chair": (0.48, 0.54, 0.88),
    "DiningTable": (1.47, 0.96, 0.76),
    "Dresser": (1.20, 0.51, 0.97),
    "ArmChair": (0.94, 0.89, 0.88),
    "Bed": (1.37, 2.24, 0.91),
    "Sink": (0.66, 0.46, 1.00),  # pedestal sink; the kitchen sink is a counter module
    "Sofa": (2.40, 0.93, 0.92),
    "TVStand": (1.20, 0.60, 0.71),
    "GarbageCan": (0.45, 0.37, 0.56),
    "SideTable": (0.62, 0.39, 0.66),
    "Desk": (1.39, 0.62, 0.79),
    "CoffeeTable": (1.13, 0.66, 0.44),
    "Box": (0.40, 0.41, 0.28),
}
# Ranges the asset database spans for the few classes whose size varies a lot.
RECEPTACLE_WIDTH_RANGE: dict[str, tuple[float, float]] = {"DiningTable": (0.72, 2.81), "Bed": (0.77, 2.07)}
RECEPTACLE_HEIGHT_RANGE: dict[str, tuple[float, float]] = {"ShelvingUnit": (0.60, 2.21)}

# Room weights (Kitchen, LivingRoom, Bedroom, Bathroom), 0-2; 0 = never placed there.
_KITCHEN_ONLY = ("Apple", "Egg", "Fork", "Kettle", "Ladle", "Lettuce", "Potato", "SaltShaker",
                 "Tomato", "Knife", "Spatula", "Bread", "ButterKnife", "Spoon")
OBJECT_ROOM_WEIGHTS: dict[str, tuple[int, int, int, int]] = {
    **{name: (2, 0, 0, 0) for name in _KITCHEN_ONLY},
    "WineBottle": (1, 0, 0, 0), "Bottle": (1, 0, 0, 0),
    "SoapBottle": (2, 0, 0, 2), "SprayBottle": (1, 0, 0, 2), "DishSponge": (2, 0, 0, 1),
    "PaperTowelRoll": (1, 0, 0, 1),
    "Pencil": (1, 1, 2, 0), "Pen": (1, 1, 2, 0), "Book": (1, 1, 2, 0), "CellPhone": (1, 1, 2, 0),
    "Candle": (0, 1, 0, 2), "Newspaper": (0, 2, 0, 0), "Vase": (2, 2, 1, 0), "AlarmClock": (0, 0, 2, 0),
    "KeyChain": (0, 2, 2, 0), "Laptop": (0, 2, 2, 0), "DeskLamp": (0, 2, 2, 0),
    "RemoteControl": (0, 2, 1, 0), "Watch": (0, 2, 1, 0),
    "BaseballBat": (0, 0, 2, 0), "BasketBall": (0, 0, 1, 0), "TeddyBear": (0, 0, 1, 0),
    "TennisRacket": (0, 0, 1, 0),
    "ToiletPaper": (0, 0, 0, 2), "SoapBar": (0, 0, 0, 2), "Cloth": (0, 0, 1, 2), "TissueBox": (0, 1, 1, 1),
}
RECEPTACLE_ROOM_WEIGHTS: dict[str, tuple[int, int, int, int]] = {
    "CounterTop": (2, 0, 0, 0), "Plate": (2, 1, 0, 0), "Pot": (2, 0, 0, 0),
    "ShelvingUnit": (2, 2, 1, 0), "Chair": (2, 2, 2, 0), "DiningTable": (1, 1, 0, 0),
    "Dresser": (0, 2, 2, 1), "ArmChair": (0, 2, 1, 0), "Bed": (0, 0, 2, 0), "Sofa": (0, 2, 1, 0),
    "TVStand": (0, 2, 0, 0), "GarbageCan": (2, 2, 2, 2), "SideTable": (1, 2, 2, 1),
    "Desk": (0, 1, 2, 0), "CoffeeTable": (0, 1, 1, 0), "Box": (0, 2, 2, 0),
    # ProcTHOR puts sinks only in bathrooms; this project also sets one into the kitchen counter.
    "Sink": (1, 0, 0, 2),
}


def room_weight(table: dict[str, tuple[int, int, int, int]], name: str, room_type: str) -> int:
    """Weight (0-2) of class `name` in a room of type `room_type`."""
    return table[name][ROOM_TYPES.index(room_type)]


def compatibility(object_class: str, receptacle_class: str) -> float:
    """p(an instance of `receptacle_class` holds `object_class`), 0 when never seen there."""
    return COMPATIBILITY[object_class].get(receptacle_class, 0.0)
