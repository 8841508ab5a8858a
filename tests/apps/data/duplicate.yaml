posevote: 1
predictor: predictor/oracle
voter: voter/wvwv
voter: voter/meanshift
