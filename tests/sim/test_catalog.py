from sim import catalog


def test_vocabularies_have_the_paper_ids():
    assert len(catalog.OBJECT_CLASSES) == 41 and len(catalog.RECEPTACLE_CLASSES) == 17
    assert catalog.OBJECT_ID["Apple"] == 0 and catalog.OBJECT_ID["Cloth"] == 40
    assert catalog.OBJECT_ID["CellPhone"] == 20 and catalog.RECEPTACLE_ID["Box"] == 16
    assert catalog.RECEPTACLE_ID["Sink"] == 9 and catalog.RECEPTACLE_ID["Desk"] == 14


def test_every_class_has_size_compatibility_and_room_weights():
    for name in catalog.OBJECT_CLASSES:
        assert len(catalog.OBJECT_SIZES[name]) == 3 and min(catalog.OBJECT_SIZES[name]) > 0
        assert catalog.COMPATIBILITY[name], name
        assert all(r in catalog.RECEPTACLE_ID for r in catalog.COMPATIBILITY[name])
        assert any(catalog.OBJECT_ROOM_WEIGHTS[name])
    for name in catalog.RECEPTACLE_CLASSES:
        assert len(catalog.RECEPTACLE_SIZES[name]) == 3
        assert name in catalog.RECEPTACLE_ROOM_WEIGHTS


def test_reference_values_transcribed():
    assert catalog.compatibility("Laptop", "Desk") == 0.43
    assert catalog.compatibility("SoapBottle", "CounterTop") == 0.5
    assert catalog.compatibility("Egg", "Bed") == 0.0
    assert catalog.OBJECT_SIZES["BaseballBat"] == (0.08, 0.09, 0.96)
    assert catalog.room_weight(catalog.OBJECT_ROOM_WEIGHTS, "Apple", "Kitchen") == 2
    assert catalog.room_weight(catalog.OBJECT_ROOM_WEIGHTS, "Apple", "Bedroom") == 0
    assert catalog.room_weight(catalog.RECEPTACLE_ROOM_WEIGHTS, "Bed", "Bedroom") == 2
