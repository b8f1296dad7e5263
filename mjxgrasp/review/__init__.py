"""Reviewing a labelled dataset: the plots (:mod:`.plots`), a review recording with its layout
(:mod:`.recording`), and the replay of any row's trial (:mod:`.replay`)."""
