"""Playing games: the grammar of player names, the one env builder and its episodes, videos."""
